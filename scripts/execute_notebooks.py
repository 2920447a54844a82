"""Execute notebooks in place so they are committed with their outputs.

    python scripts/execute_notebooks.py [NOTEBOOK ...]     (default: every notebooks/*.ipynb)

Runs each notebook in a fresh kernel as tests/test_notebooks.py does (nbclient; cwd =
notebooks/, JAX_PLATFORMS=cpu, JAXCILIA_CACHE_DIR=<repo>/.jax_cache, PYTHONPATH=<repo> so the
kernel imports this checkout's jaxcilia), one at a time, except that matplotlib uses the inline
backend (the tests use Agg, under which `plt.show()` records no figure) and tqdm's warning that
ipywidgets is missing is silenced (tests/test_notebooks.py refuses saved warnings and paths of
the machine). A notebook is
written back only when every cell ran without error; volatile metadata (per-cell execution
timings) is dropped so reruns give small diffs. Prints each notebook's wall time and size.
Exit status 1 when any notebook failed.
"""

import argparse
import os
import pathlib
import sys
import time

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

ROOT = pathlib.Path(__file__).resolve().parent.parent
CELL_TIMEOUT_S = 600


def _environment():
    os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"  # figures kept as PNG
    os.environ.setdefault("JAXCILIA_CACHE_DIR", str(ROOT / ".jax_cache"))
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    # tqdm.auto (imported by numpyro) warns in a kernel without ipywidgets, naming its own path
    os.environ["PYTHONWARNINGS"] = "ignore:IProgress not found"


def _strip_volatile(nb):
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    return nb


def execute(path: pathlib.Path) -> bool:
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    t0 = time.perf_counter()
    try:
        client.execute()
    except CellExecutionError as err:
        print(f"FAILED {path.name} after {time.perf_counter() - t0:.0f} s (not written):\n{err}", file=sys.stderr)
        return False
    nbformat.write(_strip_volatile(nb), path)
    print(f"{path.name}: {time.perf_counter() - t0:.0f} s, {path.stat().st_size / 1024:.0f} kB", flush=True)
    return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=pathlib.Path,
                        help="notebooks to execute (default: every notebooks/*.ipynb)")
    args = parser.parse_args(argv)
    _environment()
    paths = [p.resolve() for p in args.notebooks] or sorted((ROOT / "notebooks").glob("*.ipynb"))
    results = [execute(p) for p in paths]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
