"""The vectorised rank R̂ and bulk/tail ESS (`inference._rank`) against ArviZ's own, element by element."""

import arviz as az
import numpy as np
import pytest

from jaxcilia.inference import _rank


def _draws(chains: int, draws: int, seed: int) -> np.ndarray:
    """(chains, draws, 8) test draws: AR(1) chains of several correlations and offsets, a
    heavy-tailed one, one with ties, one constant and one with a NaN."""
    rng = np.random.default_rng(seed)
    out = np.empty((chains, draws, 8))
    for j, phi in enumerate((0.0, 0.5, 0.9, 0.99)):
        x = np.zeros((chains, draws))
        eps = rng.standard_normal((chains, draws))
        for t in range(1, draws):
            x[:, t] = phi * x[:, t - 1] + eps[:, t]
        out[..., j] = x + 0.3 * j * np.arange(chains)[:, None]  # chains that disagree more and more
    out[..., 4] = rng.standard_cauchy((chains, draws))
    out[..., 5] = np.round(rng.standard_normal((chains, draws)), 1)  # ties
    out[..., 6] = 2.5
    out[..., 7] = rng.standard_normal((chains, draws))
    out[0, 3, 7] = np.nan
    return out


@pytest.mark.parametrize("chains, draws, seed", [(2, 100, 0), (4, 51, 1), (3, 400, 2), (2, 9, 3)])
def test_rank_diagnostics_equal_arviz_element_by_element(chains, draws, seed):
    x = _draws(chains, draws, seed)
    idata = az.from_dict(posterior={"x": x})
    reference = {
        "rhat": az.rhat(idata, method="rank")["x"].values,
        "bulk": az.ess(idata, method="bulk")["x"].values,
        "tail": az.ess(idata, method="tail")["x"].values,
    }
    mine = {"rhat": _rank.rank_rhat(x), "bulk": _rank.ess_bulk(x), "tail": _rank.ess_tail(x)}
    for name, ref in reference.items():
        np.testing.assert_array_equal(np.isnan(mine[name]), np.isnan(ref), err_msg=name)
        np.testing.assert_allclose(mine[name], ref, rtol=1e-10, atol=0, equal_nan=True, err_msg=name)
