"""Run observables with block errors, against exact identities and processes with known answers;
the external-force hook against exact momentum balance."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcilia.dpd as D


def test_block_average_of_white_noise():
    x = np.random.default_rng(0).normal(size=(20000, 2))
    mean, se = D.block_average(x, n_blocks=50)
    np.testing.assert_allclose(mean, x.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(se, 1.0 / np.sqrt(x.shape[0]), rtol=0.4)
    with pytest.raises(ValueError, match="blocks"):
        D.block_average(x[:3], n_blocks=5)


def test_autocorrelation_matches_direct_sum():
    x = np.random.default_rng(1).normal(size=(300, 3))
    c = D.autocorrelation(x, 20)
    d = x - x.mean(axis=0)
    direct = [np.mean(np.sum(d[k:] * d[: len(d) - k], axis=0) / (len(d) - k)) for k in range(21)]
    np.testing.assert_allclose(c, direct, rtol=1e-10, atol=1e-13)


def test_green_kubo_of_an_ar1_process_with_known_integral():
    """x_{n+1} = φ x_n + √(1−φ²) s ξ: c(k) = s² φ^k, so the trapezoid integral is
    dt s² (½ + φ/(1 − φ)) · V/k_BT (the cut-off far beyond the decay)."""
    rng = np.random.default_rng(2)
    phi, s, dt, n = 0.8, 1.5, 0.05, 60000
    noise = rng.normal(size=(n, 3)) * np.sqrt(1 - phi**2) * s
    x = np.empty((n, 3))
    x[0] = s * rng.normal(size=3)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + noise[k]
    volume, kT = 7.0, 1.3
    eta, se, t, running = D.green_kubo_viscosity(x, dt, volume, kT, t_cut=60 * dt, n_blocks=10)
    exact = volume / kT * dt * s**2 * (0.5 + phi / (1 - phi))
    assert running[0] == 0.0 and t[-1] == pytest.approx(60 * dt)
    assert 0 < se < 0.05 * exact
    assert abs(eta - exact) < 4 * se


def test_cosine_shear_viscosity_inverts_the_steady_profile():
    """Frames of v_x = v₀ cos(2πz/L) + thermal noise: v₀ and η = nAL²/(4π²v₀) come back."""
    rng = np.random.default_rng(3)
    box, n, frames, v0, A = 5.0, 375, 200, 0.4, 0.2
    x = rng.uniform(0, box, (frames, n, 3))
    v = rng.normal(size=(frames, n, 3))
    v[..., 0] += v0 * np.cos(2 * np.pi * x[..., 2] / box)
    eta, se, v0_got, v0_se = D.cosine_shear_viscosity(x, v, box, A, n_blocks=10)
    assert abs(v0_got - v0) < 4 * v0_se
    assert v0_se == pytest.approx(np.sqrt(2.0 / (n * frames)), rel=0.5)
    assert eta == pytest.approx(n / box**3 * A * box**2 / (4 * np.pi**2 * v0_got), rel=1e-12)
    assert se == pytest.approx(eta * v0_se / v0_got, rel=1e-12)


def test_radial_distribution_of_an_ideal_gas_with_user_bins():
    rng = np.random.default_rng(4)
    box, n = 6.0, 300
    frames = rng.uniform(0, box, (40, n, 3))
    edges = np.array([0.3, 0.8, 1.0, 1.7, 2.9])
    r, g, se = D.radial_distribution_se(frames, box, edges=edges, n_blocks=8)
    np.testing.assert_allclose(r, 0.5 * (edges[1:] + edges[:-1]))
    assert np.all(se > 0)
    assert np.all(np.abs(g - (1 - 1 / n)) < 4 * se)  # ⟨g⟩ = (N−1)/N for N uniform points
    r_old, g_old = D.radial_distribution(frames, box, 2.0, 10)
    r_new, g_new = D.radial_distribution(frames, box, edges=np.linspace(0, 2.0, 11))
    np.testing.assert_array_equal(r_old, r_new)
    np.testing.assert_array_equal(g_old, g_new)
    with pytest.raises(ValueError, match="half the box"):
        D.radial_distribution(frames, box, 3.5, 10)


def test_self_diffusion_of_a_random_walk():
    """Brownian steps of variance 2D·dt per axis (box-wrapped): MSD = 6Dt exactly in mean."""
    rng = np.random.default_rng(5)
    box, n, frames, d, dt = 4.0, 200, 800, 0.3, 0.2
    x = np.mod(np.cumsum(rng.normal(scale=np.sqrt(2 * d * dt), size=(frames, n, 3)), axis=0), box)
    got, se = D.self_diffusion_se(x, box, dt, (5, 40), n_blocks=4)
    assert 0 < se < 0.1 * d
    assert abs(got - d) < 4 * se
    with pytest.raises(ValueError, match="blocks"):
        D.self_diffusion_se(x[:100], box, dt, (5, 40), n_blocks=4)


def test_constant_external_force_adds_momentum_exactly():
    """Pair forces conserve momentum, so P(n) = n·dt·N·f; the hook makes the dof 3N."""
    system, R = D.groot_warren_fluid(4.0, seed=1)
    f = jnp.array([0.3, -0.1, 0.05])
    pushed = D.DPDSystem(system.table, box=system.box, species=system.species,
                         inv_mass=system.inv_mass, dt=system.dt, external=D.ConstantForce(f))
    assert system.momentum_conserving and not pushed.momentum_conserving
    assert pushed.dof == 3 * system.n == system.dof + 3
    sim = D.Simulation.start(pushed, jax.random.key(2), R, skin=0.5)
    p0 = np.asarray(D.momentum(pushed, sim.state))
    sim.run(20, thermo_every=20)
    gained = np.asarray(D.momentum(pushed, sim.state)) - p0
    np.testing.assert_allclose(gained, 20 * pushed.dt * system.n * np.asarray(f), rtol=1e-10)


def test_cosine_force_field():
    R = jnp.array([[0.0, 1.0, 0.0], [0.3, 0.2, 1.25], [2.0, 0.0, 2.5]])
    F = D.CosineForce(0.7, 5.0)(R, 0.0)
    np.testing.assert_allclose(F, [[0.7, 0, 0], [0, 0, 0], [-0.7, 0, 0]], atol=1e-15)
