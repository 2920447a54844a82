"""Property-based tests (hypothesis): the exact MSD and the parameter-tree validation (issue 8),
and no hypothesis traceback at the end of the run."""

import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import jaxcilia as jc
from jaxcilia.analysis import exact_msd as msd  # the bare-array kernel of jc.msd

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

coords = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False, width=64)
# A few lengths only: each distinct (N, d) compiles once, so the examples stay cheap.
trajectories = st.sampled_from([1, 2, 5, 16, 33]).flatmap(
    lambda n: st.integers(1, 3).flatmap(lambda d: arrays(np.float64, (n, d), elements=coords))
)


def direct_msd(r):
    n = r.shape[0]
    return np.array([np.mean(np.sum((r[lag:] - r[: n - lag]) ** 2, axis=1)) for lag in range(n)])


def _assert_close(a, b, scale):
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-11 * max(scale, 1.0))


@SETTINGS
@given(trajectories)
def test_msd_equals_direct_formula(r):
    _assert_close(np.asarray(msd(r)), direct_msd(r), np.max(r**2))


@SETTINGS
@given(trajectories, st.floats(-1e3, 1e3, allow_nan=False, width=64))
def test_msd_shift_invariant(r, shift):
    _assert_close(np.asarray(msd(r + shift)), np.asarray(msd(r)), np.max(r**2))


@SETTINGS
@given(trajectories, st.floats(1e-3, 1e3, width=64))
def test_msd_scales_quadratically(r, a):
    _assert_close(np.asarray(msd(a * r)), a**2 * np.asarray(msd(r)), a**2 * np.max(r**2))


@SETTINGS
@given(trajectories)
def test_msd_time_reversal_and_per_axis_sum(r):
    full = np.asarray(msd(r))
    _assert_close(np.asarray(msd(r[::-1])), full, np.max(r**2))
    _assert_close(np.asarray(msd(r, per_axis=True)).sum(axis=1), full, np.max(r**2))


FIELDS = [
    (jc.Geometry, "length_um"),
    (jc.Geometry, "radius_um"),
    (jc.ShellMaterial, "E_z_pN_per_um2"),
    (jc.ShellMaterial, "G_over_Ez"),
    (jc.ShellMaterial, "wall_thickness_um"),
    (jc.Trap, "k_T_pN_per_um"),
    (jc.Fluid, "viscosity_pN_s_per_um2"),
    (jc.Fluid, "temperature_K"),
    (jc.BasalBody, "J_pN_um_per_rad"),
]
STRICTLY_POSITIVE = {f for _, f in FIELDS} - {"k_T_pN_per_um"}


@pytest.mark.parametrize("cls, field", FIELDS, ids=[f for _, f in FIELDS])
@settings(max_examples=25, deadline=None)
@given(value=st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=False, width=64))
def test_validation_accepts_exactly_the_physical_values(cls, field, value):
    lower_ok = value > 0 if field in STRICTLY_POSITIVE else value >= 0
    physical = lower_ok and (math.isfinite(value) or (field == "J_pN_um_per_rad" and value > 0))
    if physical:
        assert float(getattr(cls(**{field: value}), field)) == value
    else:
        with pytest.raises(ValueError, match=f"{cls.__name__}.{field}"):
            cls(**{field: value})


@pytest.mark.parametrize("unconfigured", [False, True])
def test_no_hypothesis_traceback_at_interpreter_exit(unconfigured):
    """Shutdown clears module globals before the last collections; hypothesis's gc callback then
    fails on its cleared timer (the control, `unconfigured=False`) unless conftest's
    `pytest_unconfigure` removed it."""
    code = ("import gc, sys; sys.path.insert(0, sys.argv[1]); import conftest\n"
            "from hypothesis.internal.conjecture import junkdrawer\n"
            "junkdrawer.gc_cumulative_time()\n"
            f"{'conftest.pytest_unconfigure(None)' if unconfigured else 'pass'}\n"
            "junkdrawer.__dict__['_perf_counter'] = None\n"
            "gc.collect()\n")
    run = subprocess.run([sys.executable, "-c", code, str(pathlib.Path(__file__).parent)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert ("gc_callback" in run.stderr) == (not unconfigured), run.stderr
