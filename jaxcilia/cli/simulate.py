"""`jaxcilia simulate langevin|beam`: synthetic trapped-tip traces (docs/contract.md §1)."""

import math
import pathlib
from typing import Annotated, Literal, Optional

import typer

from .. import _plausible as plausible
from .. import _progress
from .._io import atomic_dir, hold
from ..errors import InputError

K_TRAP = ("--k-trap-pn-per-um", "--k-trap-pN-per-um", "--k-T-pN-per-um", "--k-t-pn-per-um")
"""The trap stiffness k_T (pN/µm), one name in every command (`simulate langevin|beam|dpd`, `design`):
the first is canonical, the others (earlier spellings) still accepted."""

_TRACE_SUFFIXES = (".h5", ".hdf5", ".npz", ".csv", ".tdms")
_OPTION_OF_FIELD = {
    "Geometry.length_um": "--length-um",
    "Trap.k_T_pN_per_um": "--k-trap-pn-per-um",
    "BasalBody.theta_bb_um4_per_pN": "--theta-bb-um4-per-pn",
    "BasalBody.J_pN_um_per_rad": "--j-pn-um-per-rad",
    "BasalBody.alpha_pN_um_per_rad2": "--alpha-pn-um-per-rad2",
    "ShellMaterial.G_over_Ez": "--g-over-ez",
    "Fluid.temperature_K": "--temperature-c",
    "Cilium.drag_per_length_pN_s_per_um2": "--drag-per-length-pn-s-per-um2",
    "Detector.sensitivity_um": "--qpd-sensitivity-um",
    "Detector.sum_volts": "--sum-volts",
    "Detector.noise_volts_rms": "--noise-volts-rms",
    "Detector.bandwidth_hz": "--diode-f3db-hz",
    "Detector.adc_bits": "--adc-bits",
    "Detector.adc_range_volts": "--adc-range-volts",
}


def _option_error(command: str, err: ValueError) -> InputError:
    text = str(err)
    for field, option in _OPTION_OF_FIELD.items():
        if text.startswith(field):
            return InputError(f"simulate {command}: option {option}: {text}")
    return InputError(f"simulate {command}: {text}")


def _cilium(command, length_um, k_trap, theta_bb, G_over_Ez, J, alpha, drag, temperature_c, drag_model, drag_frequency_hz):
    from ..params import BasalBody, Cilium, Fluid, Geometry, ShellMaterial, Trap
    from ..solvers._drag import DRAG_MODELS, with_explicit_drag

    if drag_model not in DRAG_MODELS:
        raise InputError(f"simulate {command}: option --drag-model: {drag_model!r} is not one of {', '.join(DRAG_MODELS)}")
    if drag_model != "rft" and drag is not None:
        raise InputError(f"simulate {command}: option --drag-per-length-pn-s-per-um2: give it or --drag-model {drag_model}, not both")
    if drag_frequency_hz is not None and not (drag_frequency_hz > 0 and math.isfinite(drag_frequency_hz)):
        raise InputError(f"simulate {command}: option --drag-frequency-hz: must be positive, got {drag_frequency_hz}")
    if length_um > 0:  # a non-positive length is named by `Geometry`
        plausible.length_um(f"simulate {command}", "option --length-um", length_um)
    plausible.temperature_c(f"simulate {command}", "option --temperature-c", temperature_c)
    try:
        c = Cilium(
            geometry=Geometry(length_um=length_um),
            shell=ShellMaterial(G_over_Ez=G_over_Ez),
            basal_body=BasalBody(J_pN_um_per_rad=J, alpha_pN_um_per_rad2=alpha, theta_bb_um4_per_pN=theta_bb),
            trap=Trap(k_T_pN_per_um=k_trap),
            fluid=Fluid.water(temperature_c),
            drag_per_length_pN_s_per_um2=drag,
        )
    except ValueError as err:
        raise _option_error(command, err) from None
    return with_explicit_drag(c, drag_model, drag_frequency_hz)


def _detector(command, sensitivity, sum_volts, noise, f3db, adc_bits, adc_range):
    from ..solvers._detector import Detector

    try:
        return Detector(
            sensitivity_um=sensitivity,
            sum_volts=sum_volts,
            noise_volts_rms=noise,
            bandwidth_hz=f3db,
            adc_bits=None if adc_bits == 0 else adc_bits,
            adc_range_volts=adc_range,
        )
    except ValueError as err:
        raise _option_error(command, err) from None


MAX_SAMPLES = 5e7
"""Most samples per run (all traces): 5e7 × 6 float64 columns (x, y, four quadrants) is 2.4 GB."""
_RANGES = {  # option: (least, most, likely mistake beyond the most)
    "--k-trap-pn-per-um": (0.0, 1e4, "an optical trap is ~0.1–1000 pN/µm; looks like pN/m"),
    "--g-over-ez": (0.0, 1.0, "a shear modulus below the Young's modulus: G/E_z ≤ 1"),
    "--qpd-sensitivity-um": (1e-4, 100.0, "β is µm per unit signal; looks like nm"),
    "--n-nodes": (2, 2000, "a finer mesh changes nothing but the run time"),
}


def _in_ranges(command: str, **values):
    """Refuse an option outside its physical range, naming it and the likely mistake."""
    for option, value in values.items():
        lo, hi, hint = _RANGES[option]
        size = abs(value) if option == "--qpd-sensitivity-um" else value
        if not lo <= size <= hi:
            raise InputError(f"simulate {command}: option {option}: {value:g} is outside {lo:g}–{hi:g} ({hint})")


def _n_samples(command, duration_s, sample_rate_hz, n_traces) -> int:
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise InputError(f"simulate {command}: option --sample-rate-hz: must be positive, got {sample_rate_hz}")
    plausible.sample_rate_hz(f"simulate {command}", "option --sample-rate-hz", sample_rate_hz)
    n = int(round(duration_s * sample_rate_hz))
    if not (math.isfinite(duration_s) and n >= 2):
        raise InputError(f"simulate {command}: option --duration-s: need at least 2 samples, got {duration_s} s")
    if n_traces < 1:
        raise InputError(f"simulate {command}: option --n-traces: must be >= 1, got {n_traces}")
    if n * n_traces > MAX_SAMPLES:
        raise InputError(f"simulate {command}: option --duration-s: {n_traces} × {n} samples exceed {MAX_SAMPLES:g} "
                         "(memory); shorten --duration-s or lower --n-traces / --sample-rate-hz")
    return n


def _write(command, output, fmt, force, xy_um, detector, positions, sample_rate_hz, meta, seed):
    """Write each trace (volts through the detector, or positions) as one file or a folder + manifest."""
    import jax
    import numpy as np

    from ..analysis.io import write_manifest, write_trace
    from ..solvers._detector import quadrant_voltages

    output = pathlib.Path(output)
    single = output.suffix.lower() in _TRACE_SUFFIXES
    if single and xy_um.shape[0] != 1:
        raise InputError(f"simulate {command}: option -o: {output} is one file, but --n-traces is {xy_um.shape[0]}; give a folder")
    if not single and f".{fmt}" not in _TRACE_SUFFIXES:
        raise InputError(f"simulate {command}: option --format: {fmt!r} is not one of h5, npz, csv, tdms")
    keys = jax.random.split(jax.random.key(seed + 1), xy_um.shape[0])

    def record(i, path):
        row = dict(meta, cilium_id=f"{meta['cilium_id']}_{i:03d}" if not single else meta["cilium_id"])
        if positions:
            write_trace(path, xy_um=np.asarray(xy_um[i]), metadata=row, force=force)
            return row
        row["qpd_sensitivity_um"] = float(detector.sensitivity_um)
        volts = np.asarray(quadrant_voltages(keys[i], xy_um[i], detector, sample_rate_hz))
        write_trace(path, qpd=volts, metadata=row, force=force)
        return row

    what = "positions" if positions else "QPD volts"
    if single:
        record(0, output)
        _progress.wrote(f"{output} (1 trace, {xy_um.shape[1]} samples, {what})")
        return
    with atomic_dir(output, force) as tmp:
        rows = []
        for i in _progress.iterate(range(xy_um.shape[0]), f"simulate {command}: write", unit="trace"):
            name = f"{meta['cilium_id']}_{i:03d}.{fmt}"
            rows.append(dict(record(i, tmp / name), trace_file=name))
        write_manifest(tmp / "manifest.csv", rows)
    _progress.wrote(f"{output}/ ({len(rows)} .{fmt} traces of {xy_um.shape[1]} samples, {what}) and "
                    f"{output}/manifest.csv (`jaxcilia analyze {output}` reads it)")


Output = Annotated[
    pathlib.Path,
    typer.Option("-o", "--output", help="A trace file (.h5, .npz, .csv, .tdms) for one trace, or a folder (traces + manifest.csv)."),
]
Force = Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")]
LengthUm = Annotated[float, typer.Option("--length-um", help="Cilium length L, µm.")]
KTrap = Annotated[float, typer.Option(*K_TRAP, help="Trap stiffness k_T, pN/µm.")]
ThetaBB = Annotated[float, typer.Option("--theta-bb-um4-per-pn", "--theta-bb-um4-per-pN", help="Basal-body noise θ_bb = MSD_bb/γ₀, µm⁴/pN (eq 7).")]
GOverEz = Annotated[float, typer.Option("--g-over-ez", "--G-over-Ez", help="Shell shear modulus ratio G/E_z (eqs 5, 30).")]
JOption = Annotated[float, typer.Option("--j-pn-um-per-rad", "--J-pN-um-per-rad", help="Basal rotary stiffness J, pN·µm/rad (inf: clamped).")]
Drag = Annotated[
    Optional[float],
    typer.Option("--drag-per-length-pn-s-per-um2", "--drag-per-length-pN-s-per-um2", help="Drag per length γ₀, pN·s/µm² (default: resistive-force theory)."),
]
DragModel = Annotated[
    Literal["rft", "oseen-lamb"],
    typer.Option("--drag-model", help="γ₀ from rft (resistive-force theory) or oseen-lamb (eqs 14, 15)."),
]
DragFreq = Annotated[
    Optional[float],
    typer.Option("--drag-frequency-hz", help="Frequency of the Oseen–Lamb drag, Hz (default: the tip corner frequency)."),
]
TempC = Annotated[float, typer.Option("--temperature-c", help="Bath temperature, °C.")]
Duration = Annotated[float, typer.Option("--duration-s", help="Record length per trace, s.")]
Rate = Annotated[float, typer.Option("--sample-rate-hz", help="QPD sample rate, Hz.")]
NTraces = Annotated[int, typer.Option("--n-traces", help="Number of independent trapped tips.")]
Seed = Annotated[int, typer.Option("--seed", help="PRNG seed (same seed, same traces).")]
NoBB = Annotated[bool, typer.Option("--no-basal-body", help="Thermal noise only (no eq 7 basal-body noise).")]
Positions = Annotated[bool, typer.Option("--positions", help="Write positions xy_um (µm) instead of QPD volts.")]
Fmt = Annotated[Literal["h5", "npz", "csv", "tdms"], typer.Option("--format", help="File format inside an output folder.")]
Treatment = Annotated[str, typer.Option("--treatment", help="Treatment label written to each trace.")]
CiliumId = Annotated[str, typer.Option("--cilium-id", help="cilium_id (a prefix when several traces).")]
Sensitivity = Annotated[float, typer.Option("--qpd-sensitivity-um", help="QPD sensitivity β, µm per unit normalised signal.")]
SumVolts = Annotated[float, typer.Option("--sum-volts", help="Total QPD signal ΣQ, V.")]
Noise = Annotated[float, typer.Option("--noise-volts-rms", help="White detector noise per quadrant, V rms.")]
F3db = Annotated[float, typer.Option("--diode-f3db-hz", help="Diode first-order low-pass corner f_3dB, Hz (inf: none).")]
AdcBits = Annotated[int, typer.Option("--adc-bits", help="ADC resolution, bits (0: no quantisation).")]
AdcRange = Annotated[float, typer.Option("--adc-range-volts", help="ADC input span [0, range], V.")]


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    """Add `simulate langevin` and `simulate beam`."""

    @simulate_app.command("langevin")
    def langevin(
        output: Output = ...,
        length_um: LengthUm = 5.0,
        k_trap: KTrap = 15.5,
        theta_bb: ThetaBB = 5.89e-6,
        g_over_ez: GOverEz = 4.28e-6,
        j_rot: JOption = math.inf,
        drag: Drag = None,
        drag_model: DragModel = "rft",
        drag_frequency_hz: DragFreq = None,
        temperature_c: TempC = 39.0,
        mass: Annotated[float, typer.Option("--mass-pn-s2-per-um", "--mass-pN-s2-per-um", help="Effective tip mass m, pN·s²/µm (0: overdamped).")] = 0.0,
        duration_s: Duration = 10.0,
        sample_rate_hz: Rate = 1e4,
        n_traces: NTraces = 1,
        seed: Seed = 0,
        no_basal_body: NoBB = False,
        positions: Positions = False,
        fmt: Fmt = "h5",
        treatment: Treatment = "untreated",
        cilium_id: CiliumId = "sim_langevin",
        sensitivity: Sensitivity = 0.5,
        sum_volts: SumVolts = 4.0,
        noise: Noise = 0.0,
        f3db: F3db = math.inf,
        adc_bits: AdcBits = 16,
        adc_range: AdcRange = 10.0,
        force: Force = False,
    ):
        """Trapped-tip Langevin traces (eqs 2, 7; exact OU sampling) → QPD volts → trace files.

        The session field is set to "synthetic-langevin-seed<S>" to label the data.
        """
        import jax

        from ..solvers._langevin import simulate_tip

        hold(output, force, folder=pathlib.Path(output).suffix.lower() not in _TRACE_SUFFIXES)
        _in_ranges("langevin", **{"--k-trap-pn-per-um": k_trap, "--g-over-ez": g_over_ez, "--qpd-sensitivity-um": sensitivity})
        c = _cilium("langevin", length_um, k_trap, theta_bb, g_over_ez, j_rot, 0.0, drag, temperature_c, drag_model, drag_frequency_hz)
        det = _detector("langevin", sensitivity, sum_volts, noise, f3db, adc_bits, adc_range)
        n = _n_samples("langevin", duration_s, sample_rate_hz, n_traces)
        if not (mass >= 0 and math.isfinite(mass)):
            raise InputError(f"simulate langevin: option --mass-pn-s2-per-um: must be >= 0, got {mass}")
        xy = simulate_tip(
            c, jax.random.key(seed), n, sample_rate_hz, n_traces, mass if mass > 0 else 0.0,
            basal_body=not no_basal_body, progress=_progress.counter(n, "simulate langevin", unit="sample"),
        )
        meta = _meta(cilium_id, treatment, length_um, sample_rate_hz, temperature_c, f"synthetic-langevin-seed{seed}")
        _write("langevin", output, fmt, force, xy, det, positions, sample_rate_hz, meta, seed)

    @simulate_app.command("beam")
    def beam(
        output: Output = ...,
        length_um: LengthUm = 5.0,
        k_trap: KTrap = 15.5,
        theta_bb: ThetaBB = 5.89e-6,
        g_over_ez: GOverEz = 4.28e-6,
        j_rot: JOption = math.inf,
        alpha: Annotated[
            float, typer.Option("--alpha-pn-um-per-rad2", "--alpha-pN-um-per-rad2", help="Nonlinear base coefficient α of Jθ + αθ², pN·µm/rad² (needs finite J, --no-basal-body).")
        ] = 0.0,
        drag: Drag = None,
        drag_model: DragModel = "rft",
        drag_frequency_hz: DragFreq = None,
        temperature_c: TempC = 39.0,
        n_nodes: Annotated[int, typer.Option("--n-nodes", help="Finite-element nodes along the cilium, base included.")] = 32,
        duration_s: Duration = 10.0,
        sample_rate_hz: Rate = 1e4,
        n_traces: NTraces = 1,
        seed: Seed = 0,
        no_basal_body: NoBB = False,
        positions: Positions = False,
        fmt: Fmt = "h5",
        treatment: Treatment = "untreated",
        cilium_id: CiliumId = "sim_beam",
        sensitivity: Sensitivity = 0.5,
        sum_volts: SumVolts = 4.0,
        noise: Noise = 0.0,
        f3db: F3db = math.inf,
        adc_bits: AdcBits = 16,
        adc_range: AdcRange = 10.0,
        force: Force = False,
    ):
        """Stochastic Euler–Bernoulli beam (eq 8; exact modal stepping): tip traces → trace files.

        The session field is set to "synthetic-beam-seed<S>" to label the data.
        """
        import jax

        from ..solvers._beam import simulate_beam

        hold(output, force, folder=pathlib.Path(output).suffix.lower() not in _TRACE_SUFFIXES)
        _in_ranges("beam", **{"--k-trap-pn-per-um": k_trap, "--g-over-ez": g_over_ez, "--qpd-sensitivity-um": sensitivity,
                              "--n-nodes": n_nodes})
        c = _cilium("beam", length_um, k_trap, theta_bb, g_over_ez, j_rot, alpha, drag, temperature_c, drag_model, drag_frequency_hz)
        det = _detector("beam", sensitivity, sum_volts, noise, f3db, adc_bits, adc_range)
        n = _n_samples("beam", duration_s, sample_rate_hz, n_traces)
        if n_nodes < 2:
            raise InputError(f"simulate beam: option --n-nodes: must be >= 2, got {n_nodes}")
        if alpha != 0 and not no_basal_body:
            raise InputError("simulate beam: option --alpha-pn-um-per-rad2: a nonlinear base needs --no-basal-body")
        if alpha != 0 and math.isinf(j_rot):
            raise InputError("simulate beam: option --alpha-pn-um-per-rad2: a nonlinear base needs a finite --j-pn-um-per-rad")
        xy = simulate_beam(
            c, jax.random.key(seed), n, sample_rate_hz, n_traces, n_nodes,
            basal_body=not no_basal_body, progress=_progress.counter(n, "simulate beam", unit="sample"),
        )
        meta = _meta(cilium_id, treatment, length_um, sample_rate_hz, temperature_c, f"synthetic-beam-seed{seed}")
        _write("beam", output, fmt, force, xy, det, positions, sample_rate_hz, meta, seed)


def _meta(cilium_id, treatment, length_um, sample_rate_hz, temperature_c, session) -> dict:
    return {
        "cilium_id": cilium_id,
        "treatment": treatment,
        "length_um": length_um,
        "sample_rate_hz": sample_rate_hz,
        "temperature_c": temperature_c,
        "session": session,
    }
