"""Sweep: sharded over two host devices = unsharded; eq 7 comparison recovers θ_bb exactly."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, SweepResult, compare_eq7, sweep, trend
from jaxcilia.models import stochastic

_SCRIPT = """
import json, jax
jax.config.update("jax_enable_x64", True)
from jaxcilia import params
from jaxcilia.cgmodel import CGConfig, sweep, stack, build
from jaxcilia.cgmodel._sweep import _shard
base = params.Cilium(shell=params.ShellMaterial(n_shells=1))
cfg = CGConfig(base="fixed", n_segments=3)
r = sweep(base, [2.0, 6.0], [312.15], cfg, n_samples=30, every=5, burn_in=0, n_blocks=3, chunk=30)
m = _shard(stack([build(base, cfg), build(base, cfg)]), 2)
print(json.dumps({"devices": len(jax.devices()), "shards": len(m.positions.sharding.device_set),
                  "tips": r.tips_um.tolist()}))
"""


def _tiny_sweep():
    base = params.Cilium(shell=params.ShellMaterial(n_shells=1))
    return sweep(base, [2.0, 6.0], [312.15], CGConfig(base="fixed", n_segments=3),
                 n_samples=30, every=5, burn_in=0, n_blocks=3, chunk=30)


def test_sharded_sweep_equals_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["devices"] == 2 and got["shards"] == 2
    local = _tiny_sweep()
    np.testing.assert_allclose(np.asarray(got["tips"]), local.tips_um, rtol=1e-9, atol=1e-15)
    assert local.tips_um.shape == (2, 30, 3) and np.all(np.isfinite(local.tips_um))


def _synthetic(theta, se_rel=0.02):
    L = np.array([2.0, 4.0, 6.0, 8.0, 10.0] * 2)
    T = np.array([312.15] * 5 + [900.0] * 5)
    k_cil = 3.0 / L**3 * 5.0
    k_T = np.full(L.size, 1.5)
    kT = 4.3097e-3
    th = np.where(T > 400.0, theta, 0.0)
    msd = np.asarray(stochastic.msd_inf_active(k_cil, k_T, L, th, kT))
    return SweepResult(L, T, msd, se_rel * msd, np.ones(L.size), k_cil, k_T, kT, np.zeros((L.size, 1, 3)),
                       np.ones(L.size))


def test_compare_eq7_recovers_theta_and_passive_plateau():
    r = _synthetic(theta=2e-3)
    cmp = compare_eq7(r)
    est, se = cmp.theta_bb_um4_per_pN[900.0]
    assert est == pytest.approx(2e-3, rel=1e-10) and se > 0
    assert cmp.theta_bb_um4_per_pN[312.15][0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(cmp.predicted_um2, r.msd_inf_um2, rtol=1e-10)
    assert cmp.chi2[900.0][0] == pytest.approx(0.0, abs=1e-12)
    passive = 2 * r.kbt_pN_um / (r.k_cilium_pN_per_um + r.k_T_pN_per_um)
    np.testing.assert_allclose(cmp.passive_um2, passive, rtol=1e-14)
    assert trend(r, 312.15)[0] > 0  # eq 7 passive plateau rises with L
