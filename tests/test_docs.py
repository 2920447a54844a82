"""Every `docs/<file>.md §N` cited in the project resolves to a section heading of that file, and
nothing cites the notes that are not in the repository."""

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
NUMBER = r"\d+(?:\.\d+)*"
CITATION = re.compile(rf"docs/(\w+)\.md((?:\s*(?:,|and)?\s*§{NUMBER}(?:–{NUMBER})?)*)")
HEADING = re.compile(rf"^#{{2,4}} ({NUMBER})\.? ", re.MULTILINE)


def _sources():
    for folder in ("jaxcilia", "tests", "benchmarks", "notebooks", "scripts", "docs"):
        for p in sorted((ROOT / folder).rglob("*")):
            if p.suffix in (".py", ".ipynb", ".md", ".html") and "__pycache__" not in p.parts:
                yield p
    yield ROOT / "README.md"


def _citations():
    for p in _sources():
        for m in CITATION.finditer(p.read_text(encoding="utf-8")):
            yield p.relative_to(ROOT), m.group(1), re.findall(NUMBER, m.group(2))


def test_every_cited_section_exists():
    sections = {}
    missing, count = [], 0
    for where, name, numbers in _citations():
        doc = ROOT / "docs" / f"{name}.md"
        if name not in sections:
            sections[name] = set(HEADING.findall(doc.read_text(encoding="utf-8"))) if doc.is_file() else None
        if sections[name] is None:
            missing.append(f"{where}: docs/{name}.md does not exist")
            continue
        for n in numbers:
            count += 1
            if n not in sections[name]:
                missing.append(f"{where}: docs/{name}.md §{n} has no heading")
    assert missing == []
    assert count >= 60  # the package does cite the docs (a broken pattern would find nothing)


def test_no_citation_of_notes_outside_the_repository():
    stale = [f"{p.relative_to(ROOT)}: {m}" for p in _sources() if p.parent.name != "docs"
             for m in re.findall(r"\b(?:SPEC|INTERFACES|STYLE)\.md\b|\bSPEC §", p.read_text(encoding="utf-8"))]
    assert stale == []


def _sub_commands(script: pathlib.Path) -> set[str]:
    """The sub-commands of a benchmark script (argparse's `{a,b,c}` in its `--help`)."""
    if "add_subparsers" not in script.read_text(encoding="utf-8"):
        return set()
    done = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-500:]
    return set(re.search(r"\{([\w,-]+)\}", done.stdout).group(1).split(","))


def test_make_bench_runs_every_benchmark():
    """`make bench` (docs/architecture.md, "A new benchmark") names every script of benchmarks/,
    and every sub-command of a script that has them, at a short setting."""
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    block = re.search(r"^BENCH_SHORT := \\\n((?:\t.*\n)+)", text, re.MULTILINE).group(1)
    entries = re.findall(r'"([\w.]+\.py)((?: [^"]*)?)"', block)
    listed = {script for script, _ in entries}
    scripts = {p.name for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_")}  # _x.py: helpers
    assert scripts - listed == set(), f"benchmarks missing from BENCH_SHORT: {sorted(scripts - listed)}"
    assert listed - scripts == set(), f"BENCH_SHORT names missing scripts: {sorted(listed - scripts)}"
    for script in sorted(listed):
        commands = _sub_commands(ROOT / "benchmarks" / script)
        used = {args.split()[0] for s, args in entries if s == script and args.strip()}
        assert commands <= used, f"{script}: sub-commands {sorted(commands - used)} not in BENCH_SHORT"
