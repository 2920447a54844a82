"""The demo, across every stage: the bundled synthetic raw traces → cohort (`jaxcilia.analysis`)
→ fit (`jaxcilia.inference`) → report and outputs (`jaxcilia.report`). The one module that
imports them all.

The fit uses `fit`'s defaults: the "se+extra" likelihood on the analysis' per-trace standard
errors, the cilium's stiffness at the cohort's median length. The report (and the CLI's
stdout) opens with one sentence per treatment on its cilia's stiffness against untreated; on the
bundled data, with a sentence saying that they are synthetic (`SYNTHETIC`).
"""

import dataclasses
import filecmp
import pathlib
import sys

from ._io import atomic_dir, hold
from .data import path as bundled_data
from .errors import InputError
from .inference.fitting import fit
from .report.outputs import write_outputs
from .traces import SUFFIXES

TRACE_SUFFIXES = tuple(s for s in SUFFIXES if s != ".csv")
"""The demo's trace files: every format but CSV, whose traces carry no metadata without a manifest."""
SYNTHETIC = "the bundled traces of data/, simulated by scripts/make_bundled_data.py"
"""`Fit.info["synthetic"]` of a demo on bundled traces (`bundled`): the report then says its data are synthetic."""


def bundled(traces) -> bool:
    """Whether every trace file is one of the bundled synthetic traces (same name, same bytes)."""
    home = bundled_data("traces")
    return bool(traces) and all((home / p.name).is_file() and filecmp.cmp(p, home / p.name, shallow=False)
                                for p in map(pathlib.Path, traces))


def run_demo(output, data, *, warmup=1000, samples=1000, chains=4, seed=0, compare=False, force=False, progress=True):
    """Analyse every trace file in `data`, fit the cohort, and write everything to `output`.

    Writes `cohort.csv` (the analysis table) beside the `fit` outputs (docs/contract.md §5.1).
    Returns the `Fit`.
    """
    from .analysis import analyze_traces

    data = pathlib.Path(data)
    traces = sorted(p for p in data.glob("*") if p.suffix.lower() in TRACE_SUFFIXES)
    if not traces:
        raise InputError(f"{data}: no trace files ({', '.join(TRACE_SUFFIXES)}); run scripts/make_bundled_data.py")
    hold(output, force, inputs=[data, *traces], folder=True)
    with atomic_dir(output, force) as tmp:
        print(f"analysing {len(traces)} raw QPD traces in {data} (synthetic, see data/README.md)", file=sys.stderr)
        cohort = analyze_traces(traces, progress=progress)
        cohort.to_csv(tmp / "cohort.csv", index=False)
        result = fit(cohort, warmup=warmup, samples=samples, chains=chains, seed=seed, compare=compare,
                     progress_bar=progress)
        if bundled(traces):
            result = dataclasses.replace(result, info={**result.info, "synthetic": SYNTHETIC})
        write_outputs(result, tmp)
    return result
