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
    assert not set(jc._MOVED) & set(jc.__all__)  # e.g. k_eff, msd_inf_*: reached through jaxcilia.models.<module>
    assert jc.msd.__module__ == "jaxcilia.analysis._msd"  # the empirical MSD, not solvers.msd or models.cilium.msd


def test_a_removed_name_still_works_with_a_deprecation_naming_its_home():
    with pytest.warns(DeprecationWarning, match=r"jaxcilia\.models\.stochastic\.msd_inf_passive"):
        moved = jc.msd_inf_passive
    assert moved is stochastic.msd_inf_passive
    assert "msd_inf_passive" not in dir(jc)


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
