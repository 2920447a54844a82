"""`fit` takes each cilium's k_BT from the cohort's `temperature_c` (issue 30), checked against
the closed form on the parameter tree (eq 7: MSD∞ = 2k_BT/k_eff + k_cil²θ_bb/(k_eff·L))."""

import equinox as eqx
import jax
import numpy as np
import pandas as pd
import pytest
from numpyro import handlers

import jaxcilia as jc
from jaxcilia import units
from jaxcilia.errors import InputError
from jaxcilia.inference import lsq, population
from jaxcilia.inference.cohort import read_cohort
from jaxcilia.inference.model import ModelSettings
from jaxcilia.inference.noise import SEPlusExtra
from jaxcilia.inference.posterior import _model_inputs
from jaxcilia.inference.sampler import ModelKey, bound_model

TEMPERATURES_C = (20.0, 39.0)


def _tree(base, length_um, k_T, temperature_c, **group):
    """The closed form's own tree: one cilium, at its temperature."""
    c = eqx.tree_at(lambda c: (c.geometry.length_um, c.trap.k_T_pN_per_um, c.fluid.temperature_K), base,
                    (length_um, k_T, units.celsius_to_kelvin(temperature_c)))
    if "G_over_Ez" in group:
        c = eqx.tree_at(lambda c: c.shell.G_over_Ez, c, group["G_over_Ez"])
    if "theta_bb_um4_per_pN" in group:
        c = eqx.tree_at(lambda c: c.basal_body.theta_bb_um4_per_pN, c, group["theta_bb_um4_per_pN"])
    return c


def _cohort(temps_c, lengths_um, msd_um2, se_um2=None):
    n = len(lengths_um)
    table = pd.DataFrame({"cilium_id": [f"c{i}" for i in range(n)], "treatment": "untreated",
                          "length_um": lengths_um, "msd_inf_um2": msd_um2,
                          "msd_inf_se_um2": 0.05 * np.asarray(msd_um2) if se_um2 is None else se_um2,
                          "temperature_c": temps_c})
    return read_cohort(table.astype(str))


def test_the_model_mean_is_the_closed_form_at_each_cilium_temperature():
    base = jc.Cilium()
    lengths = np.array([3.0, 6.0, 3.0, 6.0])
    temps = np.array([TEMPERATURES_C[0], TEMPERATURES_C[0], TEMPERATURES_C[1], TEMPERATURES_C[1]])
    cohort = _cohort(temps, lengths, np.full(4, 1e-3))
    settings = ModelSettings(variant=population.get_variant("shell-bb"), noise=SEPlusExtra())
    data = {**_model_inputs(cohort, settings), "base": cohort.physics(base)}
    model = bound_model(ModelKey(settings, 1))
    trace = handlers.trace(handlers.seed(model, jax.random.PRNGKey(3))).get_trace(**data)
    value = lambda name: np.asarray(trace[name]["value"])
    k_T, G, theta = float(value("k_T_pN_per_um")), float(value("G_over_Ez")[0]), float(value("theta_bb_um4_per_pN")[0])
    mean = np.asarray(trace["msd_inf_um2"]["fn"].loc)
    closed = [float(jc.models.cilium.msd_inf(_tree(base, L, k_T, t, G_over_Ez=G, theta_bb_um4_per_pN=theta)))
              for L, t in zip(value("length_true_um"), temps)]
    np.testing.assert_allclose(mean, closed, rtol=1e-12)
    # the passive part alone scales with k_BT: at one length, the two temperatures differ by T1/T2
    passive = [float(jc.models.cilium.msd_inf(_tree(base, 3.0, k_T, t, G_over_Ez=G, theta_bb_um4_per_pN=0.0)))
               for t in TEMPERATURES_C]
    t_k = [float(units.celsius_to_kelvin(t)) for t in TEMPERATURES_C]
    assert passive[0] / passive[1] == pytest.approx(t_k[0] / t_k[1], rel=1e-12)


def test_least_squares_recover_the_truth_only_with_each_cilium_temperature():
    """A noise-free classical cohort at 20 and 39 °C: with per-cilium k_BT the paper's least squares
    fit it exactly (rss ≈ 0, EI and k_T recovered); at one temperature for all they cannot."""
    base = jc.Cilium()
    variant = population.get_variant("classical")
    EI, k_T = 40.0, 12.0
    lengths = np.tile(np.linspace(3.0, 9.0, 6), 2)
    temps = np.repeat(TEMPERATURES_C, 6)
    msd = np.array([2 * float(units.kbt_pN_um(units.celsius_to_kelvin(t))) / (3 * EI / L**3 + k_T)
                    for L, t in zip(lengths, temps)])  # eq 7 with θ_bb = 0, k_cil = 3EI/L³ (eq 1a)
    with_t = lsq.paper_protocol(variant, base, _cohort(temps, lengths, msd))[-1]
    assert with_t.rss < 1e-16
    assert with_t.free[lsq.K_T][0] == pytest.approx(k_T, rel=1e-6)
    assert with_t.free[("untreated", "EI_pN_um2")][0] == pytest.approx(EI, rel=1e-6)
    table = pd.DataFrame({"cilium_id": [f"c{i}" for i in range(12)], "treatment": "untreated", "length_um": lengths,
                          "msd_inf_um2": msd})
    without = lsq.paper_protocol(variant, base, read_cohort(table.astype(str)))[-1]
    assert without.rss > 1e-4


@pytest.mark.parametrize("cell, message", [("312.15", "looks like kelvin"), ("-5", "bath temperature"),
                                           ("", "temperature_c"), ("warm", "not a number")])
def test_a_bad_temperature_is_refused_naming_its_line(cell, message):
    temps = ["39", "39", cell]
    with pytest.raises(InputError, match=message) as err:
        _cohort(temps, [3.0, 4.0, 5.0], [1e-3] * 3)
    assert "line 4" in str(err.value) and "temperature_c" in str(err.value)
