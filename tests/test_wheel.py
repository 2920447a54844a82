"""The demo from a built wheel: the bundled data ship as package data and are found from any folder.

The wheel is built offline (`pip wheel --no-build-isolation --no-index`, with the setuptools the
test extra declares) from a copy of the sources, unpacked, and imported from a folder that is not
the checkout, with the checkout kept off `sys.path`.
"""

import json
import pathlib
import shutil
import subprocess
import sys
import tomllib
import zipfile

ROOT = pathlib.Path(__file__).resolve().parent.parent

PROBE = r"""
import json, pathlib, sys
import jaxcilia
from jaxcilia.cli.fit import DATA_DIR
from jaxcilia.pipeline import TRACE_SUFFIXES
traces = sorted(p.name for p in (DATA_DIR / "traces").glob("*") if p.suffix.lower() in TRACE_SUFFIXES)
print(json.dumps({"package": jaxcilia.__file__, "data": str(DATA_DIR), "traces": traces,
                  "readme": (DATA_DIR / "README.md").read_text().count("SYNTHETIC"),
                  "cohort_lines": len((DATA_DIR / "synthetic_cohort.csv").read_text().splitlines()),
                  "path": sys.path}))
"""


def _build_wheel(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src)
    for name in ("jaxcilia", "data"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-q", "-w", str(out), str(src)], check=True, timeout=300, capture_output=True)
    (wheel,) = out.glob("jaxcilia-*.whl")
    return wheel


def test_pyproject_lists_every_package_and_data_has_one_copy():
    """The explicit package list of pyproject.toml (needed for the data/ mapping) misses none."""
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    tree = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "jaxcilia").rglob("__init__.py")}
    assert set(listed) == tree | {"jaxcilia._data"}
    assert not (ROOT / "jaxcilia" / "data").exists() and not (ROOT / "jaxcilia" / "_data").exists()


def test_every_bundled_file_is_in_the_wheel_and_the_demo_finds_it(tmp_path):
    wheel = _build_wheel(tmp_path)
    bundled = sorted(p.relative_to(ROOT / "data").as_posix() for p in (ROOT / "data").rglob("*")
                     if p.is_file() and "__pycache__" not in p.parts)
    assert {"README.md", "synthetic_cohort.csv"} <= set(bundled)
    assert sum(f.endswith(".h5") for f in bundled) == 36
    names = set(zipfile.ZipFile(wheel).namelist())
    assert [f for f in bundled if f"jaxcilia/_data/{f}" not in names] == []

    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {"PYTHONPATH": str(site), "JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"}
    run = subprocess.run([sys.executable, "-c", PROBE], cwd=elsewhere, env=env, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert pathlib.Path(got["package"]).is_relative_to(site)
    assert pathlib.Path(got["data"]) == site / "jaxcilia" / "_data"
    assert not any((elsewhere / p).resolve() == ROOT for p in got["path"])
    assert len(got["traces"]) == 36 and got["traces"][0] == "hif_inhibitor_00.h5"
    assert got["readme"] >= 1 and got["cohort_lines"] == 76
