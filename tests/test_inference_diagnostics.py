"""Convergence gates and contraction on constructed draws with known answers."""

import arviz as az
import numpy as np
import pytest

from jaxcilia.inference import diagnostics


def _idata(shift=0.0, diverging=0, energy_ar=0.0, seed=0):
    rng = np.random.default_rng(seed)
    chains, draws = 4, 500
    x = rng.standard_normal((chains, draws)) + shift * np.arange(chains)[:, None]
    e = np.empty((chains, draws))
    e[:, 0] = rng.standard_normal(chains)
    for t in range(1, draws):  # AR(1) energy: E-BFMI ≈ 1 − ρ when ρ is large
        e[:, t] = energy_ar * e[:, t - 1] + rng.standard_normal(chains)
    div = np.zeros((chains, draws), bool)
    div.flat[:diverging] = True
    return az.from_dict(posterior={"x": x}, sample_stats={"diverging": div, "energy": e})


def _passed(idata):
    return {c.name: c.passed for c in diagnostics.convergence_checks(idata)}


def test_independent_chains_pass():
    assert all(_passed(_idata()).values())


def test_each_gate_fails_on_its_own_defect():
    assert not _passed(_idata(shift=0.5))["r_hat"]
    assert not _passed(_idata(diverging=1))["divergences"]
    assert not _passed(_idata(energy_ar=0.95))["e_bfmi"]
    sticky = az.from_dict(
        posterior={"x": np.repeat(np.random.default_rng(1).standard_normal((4, 25)), 20, axis=1)},
        sample_stats={"diverging": np.zeros((4, 500), bool), "energy": np.random.default_rng(2).standard_normal((4, 500))},
    )
    assert not _passed(sticky)["ess_bulk"]


def test_contraction_values_and_verdicts():
    rng = np.random.default_rng(3)
    prior = np.exp(2.0 * rng.standard_normal((1, 20000, 3)))
    post = np.exp(np.stack([s * rng.standard_normal((4, 1000)) for s in (0.2, 2.0, 1.0)], -1))
    idata = az.from_dict(posterior={"p": post}, prior={"p": prior}, coords={"group": ["a", "b", "c"]},
                         dims={"p": ["group"]})
    t = diagnostics.contraction_table(idata, ["p"]).set_index("group")
    assert t.loc["a", "contraction"] == pytest.approx(1 - 0.01, abs=0.003)
    assert abs(t.loc["b", "contraction"]) < 0.05
    assert t.loc["c", "contraction"] == pytest.approx(1 - 0.25, abs=0.02)
    assert t.loc["a", "verdict"] == "identified"
    assert t.loc["b", "verdict"].startswith("not identified")
    assert t.loc["c", "verdict"] == "weakly identified"
