"""Gradients of a short-run tip statistic through the step vs central finite differences (fixed noise)."""

import jax
import pytest

from jaxcilia import params
from jaxcilia.cgmodel import (CGConfig, TipRun, bending_K, build, tip_statistic, tip_statistic_grad, trap_k,
                              with_parameters)


def _fd(model, state, n, which, h):
    K, k = bending_K(model), trap_k(model)

    def f(K_, k_):
        return float(tip_statistic(with_parameters(model, K_, k_), state, n))

    if which == 0:
        return (f(K * (1 + h), k) - f(K * (1 - h), k)) / (2 * h * K)
    return (f(K, k * (1 + h)) - f(K, k * (1 - h))) / (2 * h * k)


@pytest.mark.parametrize("solvent", ["implicit", "dpd"])
def test_tip_statistic_gradient_matches_finite_differences(solvent):
    L = 1.0 if solvent == "dpd" else 2.0
    c = params.Cilium(geometry=params.Geometry(length_um=L), shell=params.ShellMaterial(n_shells=1),
                      trap=params.Trap(k_T_pN_per_um=0.5))
    config = CGConfig(base="fixed", n_segments=3 if solvent == "implicit" else 2, solvent=solvent,
                      length_unit_um=0.5 if solvent == "implicit" else 1.0, water_density=1.0)
    model = build(c, config)
    if solvent == "implicit":
        run = TipRun(model, jax.random.key(0))
        run.sample(20, 50)
        state, n = run.state, 300
    else:
        state, n = init_state_dpd(model), 20
    value, (dK, dk) = jax.jit(tip_statistic_grad, static_argnums=2)(model, state, n)
    assert float(value) > 0
    for which, g in ((0, dK), (1, dk)):
        fd = _fd(model, state, n, which, 1e-5)
        assert abs(fd) > 0
        assert float(g) == pytest.approx(float(fd), rel=1e-4)


def init_state_dpd(model):
    from jaxcilia.dpd import dpd
    from jaxcilia.cgmodel._grad import _all_pairs

    init_fn, _ = dpd(model.system)
    return init_fn(jax.random.key(1), model.positions, _all_pairs(model.n))
