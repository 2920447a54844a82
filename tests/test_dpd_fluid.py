"""Groot & Warren (1997) reference fluid: ρ = 3, a = 25, γ = 4.5, k_BT = 1, λ = 0.5, L = 5.

Tolerances: 4 block standard errors of our own run, plus half the last printed digit of the
reference (its own error bar is not published). D also allows the hydrodynamic finite-size
shift between L = 5 and the reference box (Yeh–Hummer 2.837·k_BT/(6πηL), η ≈ 0.85 for this fluid:
≈ 0.02). The pressure at dt = 0.04 is checked against LAMMPS `pair_style dpd` in the same L = 5
box (three seeds × 20 000 steps: 23.82–23.84, benchmarks/dpd.py) rather than Groot–Warren's
23.85 from a larger box, with that spread as the reference's allowance. Longer runs:
`python benchmarks/dpd.py validate`.
"""

import jax
import numpy as np
import pytest

import jaxcilia.dpd as D

BOX, STEPS, EVERY = 5.0, 4000, 5


def block_se(x, n_blocks=5):
    b = np.asarray(x)[: len(x) // n_blocks * n_blocks].reshape(n_blocks, -1).mean(axis=1)
    return b.std(ddof=1) / np.sqrt(n_blocks)


def simulate(dt, frames):
    """Equilibrate for 10 time units, then STEPS steps (dt = 0.04) or 30 time units (dt = 0.01);
    frames every EVERY steps if asked."""
    system, R = D.groot_warren_fluid(BOX, dt=dt)
    sim = D.Simulation.start(system, jax.random.key(2), R, skin=0.6)
    sim.run(int(10 / dt) // EVERY * EVERY, thermo_every=EVERY)
    if not frames:
        return sim, sim.run(int(30 / dt), thermo_every=EVERY), None
    rows, kept = [], []
    for _ in range(STEPS // EVERY):
        rows += sim.run(EVERY, thermo_every=EVERY)
        kept.append(np.asarray(sim.state.position))
    return sim, rows, np.array(kept)


@pytest.fixture(scope="module")
def run04():
    return simulate(0.04, frames=True)


@pytest.fixture(scope="module")
def run01():
    return simulate(0.01, frames=False)


def _col(rows, key):
    return np.array([r[key] for r in rows])


def test_temperature_vs_dt(run01, run04):
    T01, T04 = _col(run01[1], "temperature"), _col(run04[1], "temperature")
    assert abs(T01.mean() - 1.003) < 4 * block_se(T01) + 0.0005
    assert abs(T04.mean() - 1.029) < 4 * block_se(T04) + 0.0005


def test_pressure_full_virial(run01, run04):
    P01, P04 = _col(run01[1], "pressure"), _col(run04[1], "pressure")
    assert abs(P01.mean() - 23.65) < 4 * block_se(P01) + 0.005
    assert abs(P04.mean() - 23.83) < 4 * block_se(P04) + 0.01


def test_radial_distribution_first_peak(run04):
    frames = run04[2][::20]
    g = np.array([D.radial_distribution(f, BOX, 1.6, 40)[1] for f in frames])
    r = D.radial_distribution(frames[0], BOX, 1.6, 40)[0]
    mean = g.mean(axis=0)
    k = int(np.argmax(mean))
    se = g[:, k].std(ddof=1) / np.sqrt(len(frames))
    assert abs(mean[k] - 1.16) < 4 * se + 0.005
    assert abs(r[k] - 0.86) <= (r[1] - r[0]) * (1 + 1e-9)  # within one bin (round-off of the centres aside)


def test_self_diffusion(run04):
    frames = run04[2]
    frame_dt = EVERY * 0.04
    lags = (int(2 / frame_dt), int(6 / frame_dt))
    blocks = np.array_split(frames, 4)
    d_blocks = [D.self_diffusion(b, BOX, frame_dt, lags) for b in blocks]
    d = D.self_diffusion(frames, BOX, frame_dt, lags)
    se = np.std(d_blocks, ddof=1) / 2.0
    assert abs(d - 0.31) < 4 * se + 0.005 + 0.02


def test_momentum_conserved_and_rebuilds_not_every_step(run04):
    sim, rows, _ = run04
    assert max(r["momentum"] for r in rows) < 1e-10
    assert sim.rebuilds < 0.6 * int(sim.state.step)
