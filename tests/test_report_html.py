"""The HTML report: self-contained, one section per group, plain-language identification,
and the NOT CONVERGED banner exactly when a gate failed."""

import copy
import re

import numpy as np
import pytest

from jaxcilia.inference import diagnostics, fit
from jaxcilia.inference.synthetic import PAPER_VALUES, simulate_cohort
from jaxcilia.report import render

GROUPS = {g: PAPER_VALUES[g] for g in ("untreated", "hif_inhibitor")}


@pytest.fixture(scope="module")
def result():
    df = simulate_cohort(np.random.default_rng(3), GROUPS, n_per_group=10)
    return fit(df, chains=4, warmup=150, samples=150, compare=False, progress_bar=False)


@pytest.fixture(scope="module")
def html(result):
    return render(result)


def test_self_contained(html):
    assert not re.search(r"""(src|href)=["'](?!data:|#)""", html)
    assert html.count("data:image/png;base64,") == 2 * 4 + 2  # per group 4, contrasts, all groups' stiffness


def test_sections_and_honest_identification(result, html):
    for g in GROUPS:
        assert f"<h3>{g} (n = 10)</h3>" in html
    for heading in ("In plain words", "Contrasts against untreated", "Least squares", "Model comparison", "Diagnostics"):
        assert heading in html
    assert "of MSD∞" in html and "% of k_eff" in html
    for row in result.contraction().query("contraction < 0.1").itertuples():
        assert f"{row.parameter} ({row.group})" in html
    assert "numpyro" in html and "sampler.seed" in html
    assert ("NOT CONVERGED" in html) == (not result.converged)


def test_banner_when_a_gate_fails(result):
    failed = copy.copy(result)
    failed.__dict__["checks"] = [diagnostics.Check("divergences", 3, 0, False, "3 divergent transitions; needs 0")]
    text = render(failed, pngs={})
    assert "NOT CONVERGED" in text and "did NOT converge (divergences)" in text


def test_design_advice_for_unidentified_parameters(result, html):
    """Every weakly or not identified parameter gets a sentence in the design section."""
    weak = result.contraction()
    weak = weak[weak.verdict.map(diagnostics.needs_design)]
    assert len(weak)
    section = html.split("What design would identify it", 1)[1].split("<h2>", 1)[0]
    for r in weak.itertuples():
        assert f"{r.parameter} ({r.group})" in section
