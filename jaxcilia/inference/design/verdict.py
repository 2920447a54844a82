"""The design verdict: what a fit of the planned study would say about one parameter, and whether to trust it.

The verdict follows from the whole predicted posterior (docs/science.md §9.1), never from the
contraction alone:

1. **Known from the prior.** Where an informative prior (a calibrated k_T) alone already gives
   a contraction ≥ `diagnostics.IDENTIFIED` against the default prior, the parameter is "known
   from the prior" unless the data's own share of the posterior precision (the contraction
   against that informative prior) reaches the identified mark too. More cilia cannot help it,
   and no design advice is offered for it.
2. **The contraction's mark** (`diagnostics.verdict`): identified ≥ 0.9, weakly ≥ 0.1, else not.
3. **The predicted coverage.** Below the binomial band of `COHORTS` simulated cohorts around the
   nominal 90 % (`coverage_band`), the fit would report an interval that misses the truth too
   often; the note says so ("in most studies" below one half). Where, besides, the grid
   posterior is more than `FLAT_RATIO` times wider than the Laplace one (the likelihood flattens
   and the posterior escapes into the prior's tail) and the contraction is short of identified,
   the verdict is "not identified": what the fit would report there is the prior's pull, not the
   data (the θ_bb case of issue 27, which NUTS fits report as not identified).
4. **Grid against Laplace.** A grid sd beyond `FLAT_RATIO` × the Laplace sd is noted (the Laplace
   method is overconfident there).
"""

import math

from scipy import stats

from .. import diagnostics

FLAT_RATIO = 2.0
"""Grid sd / Laplace sd beyond which the likelihood is taken to flatten into the prior."""
BAND_TAIL = 0.025
"""Each tail of the binomial band of the predicted coverage (a 95 % band)."""

KNOWN = diagnostics.PRIOR_WORDS
NOT_IDENTIFIED = diagnostics.NOT_IDENTIFIED_WORDS
MISLEADING = "not identified: the fit would report this parameter, but its interval would miss the truth in most studies"


def coverage_band(cohorts: int, level: float) -> tuple[float, float]:
    """The central 95 % band of Binomial(cohorts, level)/cohorts: where a predicted coverage is nominal."""
    lo, hi = stats.binom.ppf([BAND_TAIL, 1 - BAND_TAIL], cohorts, level)
    return float(lo / cohorts), float(hi / cohorts)


def _misses(coverage: float) -> str:
    share = 1 - coverage
    return "most studies" if share > 0.5 else f"{share:.0%} of studies"


def verdict(contraction: float, *, coverage: float = math.nan, sd_ratio: float = math.nan, prior_contraction: float = 0.0,
            data_contraction: float | None = None, band: tuple[float, float] = (0.0, 1.0)) -> tuple[str, str]:
    """(verdict, note) of one parameter (module docstring).

    Arguments:
        contraction: predicted 1 − var_post/var_prior against the default prior.
        coverage: predicted 90 % coverage of the truth (NaN: not predicted, Laplace method).
        sd_ratio: grid posterior sd / Laplace sd (NaN: Laplace method).
        prior_contraction: the informative prior's own contraction against the default prior
            (0 without one).
        data_contraction: the contraction against the informative prior (the data's share);
            None: equal to `contraction`.
        band: the nominal band of the predicted coverage (`coverage_band`).
    """
    data_share = contraction if data_contraction is None else data_contraction
    notes = []
    if prior_contraction >= diagnostics.IDENTIFIED and data_share < diagnostics.IDENTIFIED:
        return KNOWN, f"the prior alone gives contraction {prior_contraction:.2f}; the data add {max(data_share, 0):.2f}"
    text = diagnostics.verdict(contraction)
    flat = sd_ratio > FLAT_RATIO
    if flat:
        notes.append(f"the likelihood flattens into the prior (grid sd {sd_ratio:.1f}× the Laplace sd; "
                     "the Laplace method is overconfident here)")
    if coverage < band[0]:
        if flat and contraction < diagnostics.IDENTIFIED:
            text = MISLEADING
        notes.append(f"predicted 90 % coverage {coverage:.2f}: the fit would report this parameter, but its "
                     f"interval would miss the truth in {_misses(coverage)}")
    return text, "; ".join(notes)
