"""`jaxcilia simulate langevin|beam`: synthetic trapped-tip traces (docs/contract.md §1)."""

import math
import pathlib
from typing import Annotated

import typer

from .. import _defaults as D
from .. import _plausible as plausible
from .. import _progress
from .._io import atomic_dir, hold
from ..errors import InputError
from ..traces import SUFFIXES as _TRACE_SUFFIXES
from ._options import (BathOptions, CiliumId, CiliumOptions, DetectorOptions, Force, RecordingOptions, expand_options,
                       option_error)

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
    """The tree's refusal of a field (`InputError.where`, e.g. "Trap.k_T_pN_per_um"), placed at its option."""
    err = err if isinstance(err, InputError) else InputError(str(err))
    option = _OPTION_OF_FIELD.get(err.where)
    return err.within(f"simulate {command}" if option is None else f"simulate {command}: option {option}")


def _cilium(command, cilium: CiliumOptions, bath: BathOptions, alpha: float):
    from ..params import BasalBody, Cilium, Fluid, Geometry, ShellMaterial, Trap
    from ..solvers._drag import DRAG_MODELS, with_explicit_drag

    where = f"simulate {command}"
    if bath.drag_model not in DRAG_MODELS:
        raise option_error(where, "--drag-model", f"{bath.drag_model!r} is not one of {', '.join(DRAG_MODELS)}")
    if bath.drag_model != "rft" and bath.drag is not None:
        raise option_error(where, "--drag-per-length-pn-s-per-um2", f"give it or --drag-model {bath.drag_model}, not both")
    if bath.drag_frequency_hz is not None and not (bath.drag_frequency_hz > 0 and math.isfinite(bath.drag_frequency_hz)):
        raise option_error(where, "--drag-frequency-hz", f"must be positive, got {bath.drag_frequency_hz}")
    if cilium.length_um > 0:  # a non-positive length is named by `Geometry`
        plausible.length_um(where, "option --length-um", cilium.length_um)
    plausible.temperature_c(where, "option --temperature-c", bath.temperature_c)
    try:
        c = Cilium(
            geometry=Geometry(length_um=cilium.length_um),
            shell=ShellMaterial(G_over_Ez=cilium.g_over_ez),
            basal_body=BasalBody(J_pN_um_per_rad=cilium.j_rot, alpha_pN_um_per_rad2=alpha, theta_bb_um4_per_pN=cilium.theta_bb),
            trap=Trap(k_T_pN_per_um=cilium.k_trap),
            fluid=Fluid.water(bath.temperature_c),
            drag_per_length_pN_s_per_um2=bath.drag,
        )
    except ValueError as err:
        raise _option_error(command, err) from None
    return with_explicit_drag(c, bath.drag_model, bath.drag_frequency_hz)


def _detector(command, d: DetectorOptions):
    from ..solvers._detector import Detector

    try:
        return Detector(
            sensitivity_um=d.sensitivity,
            sum_volts=d.sum_volts,
            noise_volts_rms=d.noise,
            bandwidth_hz=d.f3db,
            adc_bits=None if d.adc_bits == 0 else d.adc_bits,
            adc_range_volts=d.adc_range,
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
            raise option_error(f"simulate {command}", option, f"{value:g} is outside {lo:g}–{hi:g} ({hint})")


def _n_samples(command, r: RecordingOptions) -> int:
    where = f"simulate {command}"
    if not (r.sample_rate_hz > 0 and math.isfinite(r.sample_rate_hz)):
        raise option_error(where, "--sample-rate-hz", f"must be positive, got {r.sample_rate_hz}")
    plausible.sample_rate_hz(where, "option --sample-rate-hz", r.sample_rate_hz)
    n = int(round(r.duration_s * r.sample_rate_hz))
    if not (math.isfinite(r.duration_s) and n >= 2):
        raise option_error(where, "--duration-s", f"need at least 2 samples, got {r.duration_s} s")
    if r.n_traces < 1:
        raise option_error(where, "--n-traces", f"must be >= 1, got {r.n_traces}")
    if n * r.n_traces > MAX_SAMPLES:
        raise option_error(where, "--duration-s", f"{r.n_traces} × {n} samples exceed {MAX_SAMPLES:g} "
                           "(memory); shorten --duration-s or lower --n-traces / --sample-rate-hz")
    return n


def _checked(command, output, force, cilium: CiliumOptions, bath: BathOptions, alpha, recording: RecordingOptions,
             detector: DetectorOptions, **ranges):
    """The shared options checked, in order: the output, the ranges, the tree, the detector, the sample count."""
    hold(output, force, folder=pathlib.Path(output).suffix.lower() not in _TRACE_SUFFIXES)
    _in_ranges(command, **{"--k-trap-pn-per-um": cilium.k_trap, "--g-over-ez": cilium.g_over_ez,
                           "--qpd-sensitivity-um": detector.sensitivity}, **ranges)
    n = _n_samples(command, recording)  # the checks above need no JAX; the tree's and the detector's do
    return _cilium(command, cilium, bath, alpha), _detector(command, detector), n


def _write(command, output, force, xy_um, detector, recording: RecordingOptions, meta):
    """Write each trace (volts through the detector, or positions) as one file or a folder + manifest."""
    import jax
    import numpy as np

    from ..traces import write_manifest, write_trace
    from ..solvers._detector import quadrant_voltages

    fmt, positions, sample_rate_hz = recording.fmt, recording.positions, recording.sample_rate_hz
    output = pathlib.Path(output)
    single = output.suffix.lower() in _TRACE_SUFFIXES
    if single and xy_um.shape[0] != 1:
        raise option_error(f"simulate {command}", "-o", f"{output} is one file, but --n-traces is {xy_um.shape[0]}; give a folder")
    if not single and f".{fmt}" not in _TRACE_SUFFIXES:
        raise option_error(f"simulate {command}", "--format", f"{fmt!r} is not one of h5, npz, csv, tdms")
    keys = jax.random.split(jax.random.key(recording.seed + 1), xy_um.shape[0])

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


def register(app: typer.Typer, simulate_app: typer.Typer) -> None:
    """Add `simulate langevin` and `simulate beam`."""

    @simulate_app.command("langevin")
    @expand_options
    def langevin(
        output: Output = ...,
        cilium: CiliumOptions = CiliumOptions(),
        bath: BathOptions = BathOptions(),
        mass: Annotated[float, typer.Option("--mass-pn-s2-per-um", "--mass-pN-s2-per-um", help="Effective tip mass m, pN·s²/µm (0: overdamped).")] = 0.0,
        recording: RecordingOptions = RecordingOptions(),
        cilium_id: CiliumId = "sim_langevin",
        detector: DetectorOptions = DetectorOptions(),
        force: Force = False,
    ):
        """Trapped-tip Langevin traces (eqs 2, 7; exact OU sampling) → QPD volts → trace files.

        The session field is set to "synthetic-langevin-seed<S>" to label the data.
        """
        c, det, n = _checked("langevin", output, force, cilium, bath, D.ALPHA_PN_UM_PER_RAD2, recording, detector)
        if not (mass >= 0 and math.isfinite(mass)):
            raise option_error("simulate langevin", "--mass-pn-s2-per-um", f"must be >= 0, got {mass}")
        import jax

        from ..solvers._langevin import simulate_tip

        xy = simulate_tip(
            c, jax.random.key(recording.seed), n, recording.sample_rate_hz, recording.n_traces, mass if mass > 0 else 0.0,
            basal_body=not recording.no_basal_body, progress=_progress.counter(n, "simulate langevin", unit="sample"),
        )
        _write("langevin", output, force, xy, det, recording, _meta(cilium_id, cilium, bath, recording, "langevin"))

    @simulate_app.command("beam")
    @expand_options
    def beam(
        output: Output = ...,
        cilium: CiliumOptions = CiliumOptions(),
        alpha: Annotated[
            float, typer.Option("--alpha-pn-um-per-rad2", "--alpha-pN-um-per-rad2", help="Nonlinear base coefficient α of Jθ + αθ², pN·µm/rad² (needs finite J, --no-basal-body).")
        ] = D.ALPHA_PN_UM_PER_RAD2,
        bath: BathOptions = BathOptions(),
        n_nodes: Annotated[int, typer.Option("--n-nodes", help="Finite-element nodes along the cilium, base included.")] = 32,
        recording: RecordingOptions = RecordingOptions(),
        cilium_id: CiliumId = "sim_beam",
        detector: DetectorOptions = DetectorOptions(),
        force: Force = False,
    ):
        """Stochastic Euler–Bernoulli beam (eq 8; exact modal stepping): tip traces → trace files.

        The session field is set to "synthetic-beam-seed<S>" to label the data.
        """
        c, det, n = _checked("beam", output, force, cilium, bath, alpha, recording, detector, **{"--n-nodes": n_nodes})
        if n_nodes < 2:
            raise option_error("simulate beam", "--n-nodes", f"must be >= 2, got {n_nodes}")
        if alpha != 0 and not recording.no_basal_body:
            raise option_error("simulate beam", "--alpha-pn-um-per-rad2", "a nonlinear base needs --no-basal-body")
        if alpha != 0 and math.isinf(cilium.j_rot):
            raise option_error("simulate beam", "--alpha-pn-um-per-rad2", "a nonlinear base needs a finite --j-pn-um-per-rad")
        import jax

        from ..solvers._beam import simulate_beam

        xy = simulate_beam(
            c, jax.random.key(recording.seed), n, recording.sample_rate_hz, recording.n_traces, n_nodes,
            basal_body=not recording.no_basal_body, progress=_progress.counter(n, "simulate beam", unit="sample"),
        )
        _write("beam", output, force, xy, det, recording, _meta(cilium_id, cilium, bath, recording, "beam"))


def _meta(cilium_id, cilium: CiliumOptions, bath: BathOptions, recording: RecordingOptions, model: str) -> dict:
    return {
        "cilium_id": cilium_id,
        "treatment": recording.treatment,
        "length_um": cilium.length_um,
        "sample_rate_hz": recording.sample_rate_hz,
        "temperature_c": bath.temperature_c,
        "session": f"synthetic-{model}-seed{recording.seed}",
    }
