"""The curated top level and the checked array annotations of the science core."""

import os

import jax.numpy as jnp
import jaxtyping
import numpy as np
import pytest

import jaxcilia as jc
from jaxcilia.analysis import exact_msd
from jaxcilia.models import stochastic
from jaxcilia.solvers import _linear


def test_top_level_names_are_few_and_each_means_one_thing():
    assert len(jc.__all__) < 30 and len(set(jc.__all__)) == len(jc.__all__)
    assert jc.msd.__module__ == "jaxcilia.analysis._msd"  # the empirical MSD, not solvers.msd or models.cilium.msd


def test_the_closed_forms_live_in_their_modules_only():
    for name in ("msd_inf_passive", "k_eff", "check", "from_unconstrained", "fit_axis", "Detector"):
        assert not hasattr(jc, name) and name not in dir(jc)
    assert stochastic.msd_inf_passive.__module__ == "jaxcilia.models.stochastic"


@pytest.mark.skipif(os.environ.get("JAXCILIA_TYPECHECK", "1") == "0", reason="annotations unchecked (conftest.py)")
def test_annotations_are_checked():
    # Shapes the arithmetic alone would accept or report differently: the annotation names the argument.
    with pytest.raises(jaxtyping.TypeCheckError, match="noise_covariance"):
        _linear.ModalLinearSDE(jnp.ones(3), jnp.eye(2))  # R must be (n, n) for n rates
    with pytest.raises(jaxtyping.TypeCheckError, match="parameter 'kbt_pN_um'"):
        stochastic.msd_inf_passive(jnp.ones(3), jnp.ones(2))  # not broadcastable
    with pytest.raises(jaxtyping.TypeCheckError, match="parameter 'r'"):
        exact_msd(np.zeros((4, 2), dtype=np.complex128))  # positions are real floats
    assert float(stochastic.msd_inf_passive(2.0, np.float64(1.0))) == 1.0  # Python and NumPy floats pass
