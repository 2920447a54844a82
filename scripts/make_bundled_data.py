"""Regenerate the bundled SYNTHETIC data in data/ (see data/README.md). Fixed seeds.

1. `data/synthetic_cohort.csv`: 3 groups × 25 cilia from the closed-form population model
   (`jaxcilia.inference.synthetic.simulate_cohort`, eq 7 on eqs 5/6) at the paper's values
   (docs/science.md §6), lengths uniform on 2–10 µm, measured length ± 0.3 µm, 10 % log-normal MSD∞ error.
2. `data/traces/*.h5`: 3 groups × 12 trapped tips, 0.5 s at 10 kHz of raw QPD quadrant
   voltages: exact Ornstein–Uhlenbeck tip paths of eq 7 (`jaxcilia.solvers.simulate_tip`)
   through the QPD detector model (`jaxcilia.solvers.quadrant_voltages`, 16-bit ADC),
   written by `jaxcilia.analysis.write_trace`. `jaxcilia demo` analyses these.

Usage: python scripts/make_bundled_data.py [--out data] [--force]
"""

import argparse
import pathlib

import equinox as eqx
import jax
import numpy as np

import jaxcilia  # noqa: F401  (x64)
from jaxcilia.inference.synthetic import PAPER_K_T_PN_PER_UM, PAPER_VALUES, simulate_cohort
from jaxcilia.params import Cilium
from jaxcilia.solvers import Detector, quadrant_voltages, simulate_tip
from jaxcilia.traces import write_trace

COHORT_SEED = 20240601
TRACE_SEED = 20240602
TRACES_PER_GROUP = 12
SAMPLE_RATE_HZ = 1e4
TRACE_SECONDS = 0.5
LENGTH_SIGMA_UM = 0.3


def make_cohort(out: pathlib.Path, force: bool):
    path = out / "synthetic_cohort.csv"
    if path.exists() and not force:
        raise SystemExit(f"{path} exists; pass --force")
    simulate_cohort(np.random.default_rng(COHORT_SEED)).to_csv(path, index=False, float_format="%.6g")
    return path


def make_traces(out: pathlib.Path, force: bool):
    rng = np.random.default_rng(TRACE_SEED)
    key = jax.random.PRNGKey(TRACE_SEED)
    detector = Detector()
    folder = out / "traces"
    folder.mkdir(parents=True, exist_ok=True)
    n = int(TRACE_SECONDS * SAMPLE_RATE_HZ)
    written = []
    for label, params in PAPER_VALUES.items():
        for i in range(TRACES_PER_GROUP):
            length = float(rng.uniform(2.0, 10.0))
            c = eqx.tree_at(
                lambda t: (t.geometry.length_um, t.shell.G_over_Ez, t.basal_body.theta_bb_um4_per_pN, t.trap.k_T_pN_per_um),
                Cilium(),
                tuple(np.float64(v) for v in (length, params["G_over_Ez"], params["theta_bb_um4_per_pN"], PAPER_K_T_PN_PER_UM)),
            )
            key, k_path, k_det = jax.random.split(key, 3)
            xy = simulate_tip(c, k_path, n, SAMPLE_RATE_HZ)[0]
            volts = np.asarray(quadrant_voltages(k_det, xy, detector, SAMPLE_RATE_HZ), dtype=np.float32)
            cid = f"{label}_{i:02d}"
            written.append(write_trace(
                folder / f"{cid}.h5",
                qpd=volts,
                metadata=dict(
                    sample_rate_hz=SAMPLE_RATE_HZ, cilium_id=cid, treatment=label,
                    length_um=round(max(length + LENGTH_SIGMA_UM * rng.standard_normal(), 0.5), 2),
                    session=f"day{1 + i % 2}", temperature_c=39.0, qpd_sensitivity_um=float(detector.sensitivity_um),
                ),
                force=force,
            ))
    return written


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent.parent / "data"))
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cohort = make_cohort(out, args.force)
    traces = make_traces(out, args.force)
    size = sum(p.stat().st_size for p in traces)
    print(f"{cohort} ({cohort.stat().st_size / 1e3:.1f} kB); {len(traces)} traces, {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
