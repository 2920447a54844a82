"""Orthotropic-shell persistence length and k_eff (eqs 5, 6, 30, 31) against hand
evaluation of docs/science.md §3.2, its limits, and exact scalings."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcilia.models import shell as sh
from jaxcilia.params import ShellMaterial

KBT = 1.380649e-5 * 312.15  # pN·µm at 39 °C


def test_p_inf_hand_evaluated_with_the_papers_geometry():
    s = ShellMaterial()
    h, r, e_z, mu_z = 2.7e-3, 12.5e-3, 1e9, 0.3  # µm, µm, pN/µm², docs/science.md §3.2
    mu_phi = mu_z * 1.42e-3  # reciprocity E_z µ_φ = E_φ µ_z
    expected = math.pi**2 * h * r**3 * e_z * (1 - mu_phi**2) / (KBT * (1 - mu_z * mu_phi))
    assert float(sh.p_inf_um(s, KBT)) == pytest.approx(expected, rel=1e-14)
    # order of magnitude: a centimetre-scale filament persistence length
    assert 1e3 < expected < 1e5


def test_p_inf_scales_as_E_h_R3_over_kbt():
    base = float(sh.p_inf_um(ShellMaterial(), KBT))
    assert float(sh.p_inf_um(ShellMaterial(E_z_pN_per_um2=3e9), KBT)) == pytest.approx(3 * base, rel=1e-14)
    assert float(sh.p_inf_um(ShellMaterial(radius_um=25e-3), KBT)) == pytest.approx(8 * base, rel=1e-14)
    assert float(sh.p_inf_um(ShellMaterial(), 2 * KBT)) == pytest.approx(base / 2, rel=1e-14)


def test_p_of_L_tends_to_p_inf_for_long_filaments():
    s = ShellMaterial()
    p_inf = float(sh.p_inf_um(s, KBT))
    lengths = [1.0, 10.0, 1e2, 1e3, 1e4, 1e6]
    gaps = [1 - float(sh.persistence_length_um(s, x, KBT)) / p_inf for x in lengths]
    assert all(0 < b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-9


def test_p_of_L_long_and_short_asymptotics():
    s = ShellMaterial(G_over_Ez=1e-4, Ephi_over_Ez=2e-3, mu_z=0.25)
    p_inf = float(sh.p_inf_um(s, KBT))
    r = float(s.radius_um)
    # α → ∞: (p∞/p − 1)·α² → π²(E_z/G − 3µ_z/2)
    a = 1e5
    long = (p_inf / float(sh.persistence_length_um(s, a * r, KBT)) - 1) * a**2
    assert long == pytest.approx(math.pi**2 * (1e4 - 0.375), rel=1e-6)
    # α → 0: (p∞/p)·α⁴ → π⁴E_z/(2E_φ)
    a = 1e-4
    short = p_inf / float(sh.persistence_length_um(s, a * r, KBT)) * a**4
    assert short == pytest.approx(math.pi**4 / (2 * 2e-3), rel=1e-6)


def test_p_of_L_hand_evaluated_at_the_papers_values():
    s = ShellMaterial()
    L = 5.0
    alpha = L / 12.5e-3
    denom = 1 + math.pi**2 / alpha**2 * (1 / 4.28e-6 - 1.5 * 0.3) + math.pi**4 / (2 * alpha**4 * 1.42e-3)
    assert float(sh.persistence_length_um(s, L, KBT)) == pytest.approx(
        float(sh.p_inf_um(s, KBT)) / denom, rel=1e-14
    )


def test_mu_phi_obeys_reciprocity():
    s = ShellMaterial(mu_z=0.41, Ephi_over_Ez=0.2)
    assert float(s.mu_phi) * 1.0 == pytest.approx(0.2 * 0.41, rel=1e-15)  # µ_φ E_z = E_φ µ_z


def test_k_eff_and_the_shell_cantilever():
    s = ShellMaterial()
    L = 4.0
    p = float(sh.persistence_length_um(s, L, KBT))
    k_cil = float(sh.k_cilium_shell(s, L, KBT))
    assert k_cil == pytest.approx(3 * 9 * p * KBT / L**3, rel=1e-14)  # eq 6, 9 shells
    assert float(sh.EI_axoneme_pN_um2(s, L, KBT)) == pytest.approx(9 * p * KBT, rel=1e-14)
    assert float(sh.k_eff(k_cil, 15.5)) == pytest.approx(k_cil + 15.5, rel=1e-15)
    one = ShellMaterial(n_shells=1)
    assert float(sh.k_cilium_shell(one, L, KBT)) == pytest.approx(k_cil / 9, rel=1e-14)


def test_shell_model_stiffens_with_length_unlike_a_homogeneous_beam():
    # EI_eff = L³k/3 grows with L (p(L) rises), while a homogeneous beam keeps it constant.
    s = ShellMaterial()
    lengths = jnp.linspace(2.0, 10.0, 5)
    ei = np.asarray(jax.vmap(lambda x: sh.EI_axoneme_pN_um2(s, x, KBT))(lengths))
    assert np.all(np.diff(ei) > 0)


def test_vmap_and_grad_over_the_shell():
    s = ShellMaterial()
    lengths = jnp.linspace(2.0, 10.0, 4)
    batched = np.asarray(jax.vmap(lambda x: sh.k_cilium_shell(s, x, KBT))(lengths))
    np.testing.assert_allclose(batched, [float(sh.k_cilium_shell(s, x, KBT)) for x in lengths], rtol=1e-14)

    def f(g):
        return sh.k_cilium_shell(ShellMaterial(G_over_Ez=g), 5.0, KBT)

    g0, h = 4.28e-6, 4.28e-12
    fd = (float(f(g0 + h)) - float(f(g0 - h))) / (2 * h)
    assert float(jax.grad(f)(g0)) == pytest.approx(fd, rel=1e-6)
