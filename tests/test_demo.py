"""`jaxcilia demo` end to end at reduced size: bundled raw QPD traces → cohort → fit (all five
variants, PSIS-LOO) → report."""

import shutil

import pandas as pd

from jaxcilia.cli import main
from jaxcilia.data import path as bundled_data

DATA = bundled_data("traces")


def test_demo_raw_traces_to_report(tmp_path, capsys):
    subset = tmp_path / "traces"
    subset.mkdir()
    for group in ("untreated", "taxol", "hif_inhibitor"):
        for i in range(4):
            shutil.copy(DATA / f"{group}_{i:02d}.h5", subset)
    out = tmp_path / "demo"
    code = main(["demo", "-o", str(out), "--data", str(subset), "--warmup", "150", "--samples", "150", "--compare"])
    assert code in (0, 3)
    cohort = pd.read_csv(out / "cohort.csv")
    assert len(cohort) == 12 and sorted(cohort.treatment.unique()) == ["hif_inhibitor", "taxol", "untreated"]
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary.group) == {"all", "untreated", "taxol", "hif_inhibitor"}
    html = (out / "report.html").read_text()
    for variant in ("classical", "generalized", "shell", "shell-bb"):
        assert f'<td class="l">{variant}</td>' in html
    assert ("NOT CONVERGED" in html) == (code == 3)
    assert main(["demo", "-o", str(out), "--data", str(subset)]) == 2
    assert "--force" in capsys.readouterr().err


def test_fit_and_demo_fit_the_chosen_variant_unless_asked_to_compare():
    """Issue 31 item 5: one variant by default; the PSIS-LOO comparison of all five on request."""
    import inspect

    import typer

    from jaxcilia.cli import app
    from jaxcilia.inference import fit
    from jaxcilia.pipeline import run_demo

    assert inspect.signature(fit).parameters["compare"].default is False
    assert inspect.signature(run_demo).parameters["compare"].default is False
    commands = typer.main.get_command(app).commands
    for name in ("fit", "demo"):
        (option,) = [p for p in commands[name].params if p.name == "compare"]
        assert option.default is False and "--compare" in option.opts and "--no-compare" in option.secondary_opts


def test_bundled_data_is_labelled_synthetic():
    readme = (DATA.parent / "README.md").read_text()
    assert "SYNTHETIC" in readme
    assert len(list(DATA.glob("*.h5"))) == 36
    assert len(pd.read_csv(DATA.parent / "synthetic_cohort.csv")) == 75
