"""`fit` end to end on a small synthetic cohort: summary schema, recovery of the identified
trap stiffness, identification verdicts, saved outputs, reload, CLI exit codes."""

import shutil

import numpy as np
import pandas as pd
import pytest
from test_output_safety import _digest, _leftovers, _run, small_fs  # noqa: F401 (a fixture)

from jaxcilia import _io

from jaxcilia.cli import main
from jaxcilia.errors import InputError
from jaxcilia.inference import fit
from jaxcilia.inference.noise import SEPlusExtra
from jaxcilia.report import load, save
from jaxcilia.inference.summary import SUMMARY_COLUMNS
from jaxcilia.inference.synthetic import PAPER_VALUES, simulate_cohort

SMALL = dict(chains=4, warmup=150, samples=150, compare=False, progress_bar=False)
GROUPS = {g: PAPER_VALUES[g] for g in ("untreated", "taxol")}


@pytest.fixture(scope="module")
def cohort_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("cohort") / "cohort.csv"
    simulate_cohort(np.random.default_rng(7), GROUPS, n_per_group=10).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def result(cohort_csv):
    return fit(cohort_csv, seed=1, **SMALL)


def test_summary_schema_and_names(result):
    s = result.summary()
    assert tuple(s.columns) == SUMMARY_COLUMNS
    assert s[s.parameter == "k_T_pN_per_um"].group.tolist() == ["all"]
    for name, ratio in (("theta_bb_um4_per_pN", "theta_bb_ratio"), ("G_over_Ez", "G_over_Ez_ratio")):
        assert sorted(s[s.parameter == name].group) == ["taxol", "untreated"]
        assert s[s.parameter == f"ratio_vs_untreated:{ratio}"].group.tolist() == ["taxol"]
    assert np.all(s.q05 <= s.q50) and np.all(s.q50 <= s.q95)


def test_trap_stiffness_recovered_and_basal_body_not_identified(result):
    """k_T's 90 % interval covers the truth and is narrow; θ_bb stays close to its prior (docs/science.md §6)."""
    k = result.summary().set_index("parameter").loc["k_T_pN_per_um"]
    assert k.q05 < 15.5 < k.q95
    assert k.q95 / k.q05 < 1.2
    c = result.contraction().set_index(["group", "parameter"])
    assert c.loc[("all", "k_T_pN_per_um"), "contraction"] > 0.99
    assert (c.xs("theta_bb_um4_per_pN", level="parameter").contraction < 0.5).all()
    checks = {ch.name for ch in result.checks}
    assert checks == {"r_hat", "ess_bulk", "ess_tail", "divergences", "e_bfmi"}
    pp = result.predictive().set_index("group")
    assert pp.loc["all", "prior_coverage"] > 0.95


def test_pointwise_log_likelihood_integrates_out_the_latent_length(result):
    """The LOO log-likelihood is log ∫ p(MSD∞_i | L) p(L | L_obs,i, µ_L, τ_L) dL (the length population
    times the measurement, normalised), checked by adaptive quadrature (scipy) on the population
    forward model over ±9 measurement sds, draw by draw, to 2e-6 (docs/science.md §8.2: at most
    8e-7 measured; the shortest cilium, whose integrand is the least Gaussian, included)."""
    from scipy import integrate, stats

    from jaxcilia.inference import population
    from jaxcilia.params import Cilium

    assert result.noise == SEPlusExtra()
    post, ll = result.idata.posterior, result.idata.log_likelihood["msd_inf_um2"]
    cohort, variant = result.cohort, population.get_variant("shell-bb")
    shortest = int(np.argmin(result.cohort.length_um))
    for chain, draw, i in ((0, 3, 0), (1, 70, 7), (3, 149, 15), (2, 40, shortest)):
        g = int(cohort.group_index[i])
        point = post.isel(chain=chain, draw=draw)
        params = {name: float(point[name].values[g]) for name in variant.parameters}
        mu, sd = float(point["length_mu_log"].values[g]), float(point["length_sd_log"].values[g])
        L_obs, y = cohort.length_um[i], cohort.msd_inf_um2[i]
        se, extra = cohort.msd_inf_se_um2[i], float(point["msd_extra_sd_um2"])

        def weight(v):
            return stats.norm.pdf(v, mu, sd) * stats.norm.pdf(L_obs, np.exp(v), 0.3)

        def joint(v):
            mean = float(population.msd_inf(variant, Cilium(), np.exp(v), float(point["k_T_pN_per_um"]), params))
            return weight(v) * stats.norm.pdf(y, mean, np.hypot(se, extra))  # the default se+extra likelihood

        lo, hi = np.log(L_obs) - 9 * 0.3 / L_obs, np.log(L_obs) + 9 * 0.3 / L_obs
        num, _ = integrate.quad(joint, lo, hi, epsabs=0, epsrel=1e-12, limit=400)
        den, _ = integrate.quad(weight, lo, hi, epsabs=0, epsrel=1e-12, limit=400)
        np.testing.assert_allclose(float(ll.values[chain, draw, i]), np.log(num / den), rtol=0, atol=2e-6)


def test_a_second_fit_of_the_same_shape_compiles_nothing(result):
    """Every compiled step takes the cohort as an argument: refitting another same-shaped cohort in
    the same process traces and compiles nothing (so long loops of fits neither slow down nor
    pile up executables)."""
    import jax.monitoring

    events, listening = [], [True]
    record = lambda name, *_, **__: listening[0] and events.append(name)  # noqa: E731
    jax.monitoring.register_event_listener(record)
    jax.monitoring.register_event_duration_secs_listener(record)
    try:
        other = fit(simulate_cohort(np.random.default_rng(8), GROUPS, n_per_group=10), seed=2, **SMALL)
    finally:
        listening[0] = False
    assert [e for e in events if "compil" in e or "trace" in e] == []
    assert other.summary().loc[0, "mean"] != result.summary().loc[0, "mean"]


def test_save_load_roundtrip_and_refusal(result, tmp_path):
    out = tmp_path / "fit"
    save(result, out)
    for name in ("report.html", "summary.csv", "posterior.nc", "lsq.csv", "figures/untreated_msd_vs_length.png"):
        assert (out / name).is_file(), name
    pd.testing.assert_frame_equal(pd.read_csv(out / "summary.csv"), result.summary(), check_dtype=False)
    back = load(out)
    pd.testing.assert_frame_equal(back.summary(), result.summary())
    assert back.settings == result.settings and back.converged == result.converged
    with pytest.raises(InputError, match="--force"):
        save(result, out)
    with pytest.raises(InputError, match="missing"):
        load(tmp_path)


def test_cli_fit_exit_codes_and_report(cohort_csv, tmp_path, capsys):
    out = tmp_path / "cli"
    args = ["fit", str(cohort_csv), "-o", str(out), "--warmup", "150", "--samples", "150", "--no-compare", "--seed", "2"]
    code = main(args)
    assert code in (0, 3)
    assert (code == 3) == ("NOT CONVERGED" in (out / "report.html").read_text())
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["report", str(out)]) == code  # re-renders its own report in place
    assert main(["report", str(out), "--force"]) == code
    bad = tmp_path / "bad.csv"
    bad.write_text("cilium_id,treatment,length_um,msd_inf_um2\na,untreated,-3,5e-4\n")
    assert main(["fit", str(bad), "-o", str(tmp_path / "x")]) == 2
    assert "line 2: length_um" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


# --- issue 14: a fit folder's files are the only ones --force and `report` touch ---------


@pytest.fixture(scope="module")
def saved(result, tmp_path_factory):
    out = tmp_path_factory.mktemp("saved") / "fit"
    save(result, out)
    return out, 0 if result.converged else 3


def test_force_keeps_the_users_files_in_a_fit_folder(saved, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(saved[0], out)
    (out / "cohort.csv").write_text("the user's copy\n")
    (out / "figures" / "sketch.png").write_bytes(b"mine")
    owned = _io.owned_files(out)
    assert {"report.html", "summary.csv", "posterior.nc", "lsq.csv"} <= set(owned)
    save(load(out), out, force=True)
    assert (out / "cohort.csv").read_text() == "the user's copy\n"
    assert (out / "figures" / "sketch.png").read_bytes() == b"mine"
    assert _io.owned_files(out) == owned and _leftovers(tmp_path) == []


def test_report_rerenders_in_place_and_refuses_a_foreign_report(saved, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(saved[0], out)
    others = {p: d for p, d in _digest(out).items() if p.name != "report.html"}
    assert main(["report", str(out)]) == saved[1]  # its own report: no --force needed
    assert "<title>jaxcilia report" in (out / "report.html").read_text()
    assert {p: d for p, d in _digest(out).items() if p.name != "report.html"} == others
    capsys.readouterr()
    (out / "report.html").write_text("<html>my notes</html>\n")
    before = _digest(out)
    _run(["report", out], capsys, 2, "--force")
    assert _digest(out) == before


def test_report_reuses_the_figures_drawn_for_the_fit_and_redraws_when_they_are_not(saved, tmp_path, monkeypatch):
    """`report` (issue 31 item 5) embeds DIR/figures as saved when posterior.nc's record vouches for
    them: the re-rendered report is the saved one, byte for byte, with nothing drawn again."""
    from jaxcilia.report import figures, outputs

    out = tmp_path / "out"
    shutil.copytree(saved[0], out)
    drawn, draw = [], figures.render_png
    monkeypatch.setattr(figures, "render_png", lambda fit, **kw: drawn.append(fit.reference_length_um) or draw(fit, **kw))
    fit = outputs.rerender(out, tmp_path / "again.html")
    assert drawn == [] and (tmp_path / "again.html").read_bytes() == (out / "report.html").read_bytes()
    outputs.rerender(out, tmp_path / "redrawn.html", redraw=True)
    assert drawn == [fit.reference_length_um]
    assert (tmp_path / "redrawn.html").read_bytes() == (out / "report.html").read_bytes()  # the same figures
    outputs.rerender(out, tmp_path / "other_L.html", reference_length_um=4.0)  # the stiffness figure marks L_ref
    (out / "figures" / "untreated_pairs.png").write_bytes(b"edited")
    outputs.rerender(out, tmp_path / "edited.html")
    assert drawn == [fit.reference_length_um, 4.0, fit.reference_length_um]
    assert outputs.saved_figures(out, fit, None) is None  # a posterior.nc saved before the record: drawn


@pytest.mark.parametrize("side, damage", [
    ("posterior.nc", "truncate"), ("posterior.nc", "text"), ("lsq.csv", "empty"), ("lsq.csv", "columns"),
])
def test_corrupt_side_file_is_one_line(side, damage, saved, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(saved[0], out)
    path = out / side
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "text": b"not a netcdf file\n", "empty": b"",
                      "columns": b"a,b\n1,2\n"}[damage])
    before = _digest(out)
    _run(["report", out], capsys, 2, side)
    assert _digest(out) == before


def test_full_disk_fit_output_is_one_line(saved, small_fs, capsys):
    """`posterior.nc` is built in memory: HDF5 writing onto a full disk crashed (exit 139)."""
    with pytest.raises(OSError, match="No space left"):
        save(load(saved[0]), small_fs / "out")
    assert list(small_fs.iterdir()) == []
    _run(["report", saved[0], "-o", small_fs / "r.html"], capsys, 1, "No space left on device")
    assert list(small_fs.iterdir()) == []
