"""Every `docs/<file>.md §N` cited in the project resolves to a section heading of that file, and
nothing cites the notes that are not in the repository."""

import pathlib
import re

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
