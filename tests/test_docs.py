"""The documentation a user reads: links resolve, examples load, conventions are stated.

Every relative link (and its #anchor) in README.md, CHANGELOG.md and docs/ must name a file of
the repository (and a heading in it); every ```yaml block of the docs must load (a scenario
through the scenario loader); the file formats state the angle convention. The HTML
documentation builds with warnings as errors (Sphinx, nitpicky: every cross-reference of the
docstrings and every link between the pages resolves), every public name is in its API
reference with Args/Returns sections, and no page, docstring, comment or ``--help`` text
outside docs/BENCHMARKS.md and CHANGELOG.md speaks of issue numbers, benchmark runs or commits.
"""

from __future__ import annotations

import argparse
import inspect
import os
import re
import subprocess
import sys
from importlib import import_module
from pathlib import Path

import pytest
import yaml

import drake_crane
from drake_crane import cli
from drake_crane.scenario import scenario_from_text

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", REPO / "CHANGELOG.md", *sorted((REPO / "docs").rglob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text())
    return {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, re.M)}


def _links(path: Path) -> list[str]:
    return [m.group(1) for m in LINK.finditer(FENCE.sub("", path.read_text()))]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_relative_link_resolves(doc):
    broken = []
    for link in _links(doc):
        if re.match(r"[a-z]+:", link):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        path = (doc.parent / target).resolve() if target else doc
        if not path.exists() or REPO not in path.parents and path != REPO:
            broken.append(f"{link} (no such file in the repository)")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(f"{link} (no heading '#{anchor}' in {path.name})")
    assert not broken, f"{doc.name}: {broken}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_file_named_in_backticks_exists(doc):
    """`docs/X.md`, `../CHANGELOG.md`, `examples/tutorial.ipynb`: a path written as code
    must be a file of the repository (relative to the document, to the repository root or to
    the package, as `study/tuning.py`)."""
    missing = []
    for name in re.findall(r"`((?:\.\./|[\w-]+/)+[\w.-]+\.(?:md|ipynb|py|yaml))`", doc.read_text()):
        candidates = [(base / name).resolve() for base in (doc.parent, REPO, REPO / "drake_crane")]
        if not any(c.exists() and REPO in c.parents for c in candidates):
            missing.append(name)
    assert not missing, f"{doc.name} names files that are not in the repository: {missing}"


def test_the_docs_have_links_to_check():
    """The link pattern finds the README's links (so the test above cannot pass vacuously)."""
    assert "docs/FORMAT.md" in _links(REPO / "README.md")


def _yaml_blocks():
    for doc in DOCS:
        for i, m in enumerate(FENCE.finditer(doc.read_text())):
            if m.group(1) in ("yaml", "yml"):
                yield pytest.param(m.group(2), id=f"{doc.name}-{i}")


@pytest.mark.parametrize("text", list(_yaml_blocks()))
def test_every_yaml_example_loads(text):
    if "crane:" in text:
        scenario_from_text(text, source="YAML example")
    else:
        yaml.safe_load(text)


def test_there_is_a_yaml_example():
    assert list(_yaml_blocks())


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_no_doc_points_into_the_development_workspace(doc):
    """A user has the repository only: no "shared folder", no /work/ paths."""
    text = doc.read_text()
    assert "shared folder" not in text and "/work/" not in text


def test_the_formats_state_the_angle_convention():
    """alpha = pi/2 at rest used to be said in docs/IDENTIFICATION.md only."""
    text = (REPO / "docs" / "FORMAT.md").read_text()
    assert "`alpha = pi/2` and `beta = 0` with the payload at rest" in text
    assert "## Reference" in text and "alpha = pi/2`, `beta = 0` at rest" in text


# -- the HTML documentation and its API reference -------------------------------------------

def _sphinx_build(out: Path, *, source: Path = REPO, conf: Path = REPO / "docs") -> subprocess.CompletedProcess:
    """The README's docs build command, into ``out``, with warnings as errors."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           "-d", str(out / "doctrees"), "-c", str(conf), str(source), str(out / "html")],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)


def test_the_html_documentation_builds_without_warnings(tmp_path):
    """A broken cross-reference in a docstring, a link to a missing page or heading, a renamed
    function named in docs/api.rst or a malformed docstring is a warning, and fails here."""
    proc = _sphinx_build(tmp_path)
    assert proc.returncode == 0, f"sphinx-build failed:\n{proc.stderr[-6000:]}"
    html = tmp_path / "html"
    for page in ("index.html", "docs/index.html", "docs/api.html", "docs/cli.html", "docs/PLANNING.html",
                 "docs/howto/plan-a-cell.html", "README.html", "CHANGELOG.html"):
        assert (html / page).is_file(), page
    api = (html / "docs" / "api.html").read_text()
    assert 'id="drake_crane.planning.planner.plan_trajectory"' in api and "Raises" in api
    assert "--friction-uncertainty" in (html / "docs" / "cli.html").read_text()


def test_the_build_fails_on_a_broken_reference(tmp_path):
    """The build test can fail: with the same configuration, a page naming a function that does
    not exist and a page linking to a missing one stop the build, each with its own message."""
    source = tmp_path / "src"
    source.mkdir()
    conf = (REPO / "docs" / "conf.py").read_text()
    conf = re.sub(r'root_doc = "[^"]*"', 'root_doc = "broken"', conf)
    conf = re.sub(r"include_patterns = \[[^\]]*\]", 'include_patterns = ["broken.rst", "page.md"]', conf)
    (source / "conf.py").write_text(conf)
    (source / "broken.rst").write_text("Broken\n======\n\nSee :func:`drake_crane.plan_a_trajectory`.\n\n"
                                       ".. toctree::\n\n   page\n")
    (source / "page.md").write_text("# A page\n\nSee [the formats](NO_SUCH_PAGE.md#scenario).\n")
    proc = _sphinx_build(tmp_path / "out", source=source, conf=source)
    assert proc.returncode != 0
    assert "drake_crane.plan_a_trajectory" in proc.stderr and "NO_SUCH_PAGE" in proc.stderr, proc.stderr[-3000:]


def _public_objects():
    for name, module in sorted(drake_crane._API.items()):
        yield name, getattr(import_module(f"drake_crane.{module}"), name)


def test_every_public_name_is_in_the_api_reference():
    """A name re-exported by drake_crane/__init__.py is documented in docs/api.rst, under the
    module that defines it (so that its docstring's own references resolve)."""
    api = (REPO / "docs" / "api.rst").read_text()
    missing = [name for name, obj in _public_objects()
               if not re.search(rf"^\.\. auto\w+:: {re.escape(obj.__module__)}\.{name}$", api, re.M)
               and not re.search(rf"^\.\. auto\w+:: drake_crane\.\w+\.{name}$", api, re.M)]
    assert not missing, f"not in docs/api.rst: {missing}"


@pytest.mark.parametrize("name", sorted(drake_crane._API))
def test_every_public_function_documents_its_arguments_and_results(name):
    """Google-style sections: Args (when it takes any), Returns; a class documents its
    attributes or its constructor's arguments; an error class says what it means."""
    obj = getattr(drake_crane, name)
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{name} has no docstring"
    if isinstance(obj, type) and issubclass(obj, Exception):
        return
    if isinstance(obj, type):
        assert "Attributes:" in doc or "Args:" in doc, f"{name}: no Attributes or Args section"
        return
    params = [p for p in inspect.signature(obj).parameters.values() if p.kind is not p.VAR_KEYWORD]
    if params:
        assert "Args:" in doc, f"{name}: no Args section"
        undocumented = [p.name for p in params if not re.search(rf"^\s+{p.name}( \(.*\))?:", doc, re.M)]
        assert not undocumented, f"{name}: arguments not in its Args section: {undocumented}"
    assert "Returns:" in doc, f"{name}: no Returns section"


# -- no development history outside the history ---------------------------------------------

#: issue numbers, benchmark runs, commit ids, "main before ...", and notes that live outside
#: the repository; docs/BENCHMARKS.md and CHANGELOG.md are where such things belong.
HISTORY = re.compile("|".join([
    r"\b[Ii]ssues? #?\d+",
    r"\b[Rr]un \d+\b", r"\b[Rr]uns \d+\s*(?:and|-|,)\s*\d+",
    r"(?<![\w/.-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}(?![\w-])",
    r"\b[Mm]ain (?:before|at)\b", r"\bbefore (?:issue|this round)\b", r"\blast stop\b",
    r"\bERRATA\b", r"\bDRAKE_NOTES\b", r"\bPLANNING_NOTES\b",
]))
HISTORY_FILES = {"docs/BENCHMARKS.md", "CHANGELOG.md", "tests/test_docs.py"}  # this file: the examples below
NOT_SOURCE = {".git", ".venv", "venv", "build", "_build", "__pycache__", ".pytest_cache", ".hypothesis",
              "results", ".scratch"}
NOTEBOOK_CELL_ID = re.compile(r'\s*"id": "[0-9a-f]+",?$')


def _text_files():
    for path in sorted(REPO.rglob("*")):
        rel = path.relative_to(REPO)
        if any(part in NOT_SOURCE or part.endswith(".egg-info") for part in rel.parts) or not path.is_file():
            continue
        if rel.as_posix() in HISTORY_FILES or path.suffix not in {".py", ".md", ".rst", ".toml", ".txt",
                                                                 ".ipynb", ".yaml", ".cfg", ""}:
            continue
        try:
            yield rel, path.read_text()
        except UnicodeDecodeError:
            continue


def _history_mentions(rel: Path, text: str) -> list[str]:
    return [f"{rel}:{n}: {m.group(0)!r}" for n, line in enumerate(text.splitlines(), 1)
            if not (rel.suffix == ".ipynb" and NOTEBOOK_CELL_ID.match(line))
            for m in HISTORY.finditer(line)]


def test_the_history_pattern_finds_history():
    """The grep below cannot pass vacuously: it finds each kind of mention it is meant to."""
    for text in ("issue 24", "Issue 13's probe", "run 11", "runs 10 and 11", "runs 9-11", "against 7c599ec",
                 "(1e75314)", "main before it", "see ERRATA", "DRAKE_NOTES"):
        assert _history_mentions(Path("x.py"), text), text
    for text in ("--runs 75", "75 runs", "sweep run i", "tuning runs", "0x1f", "deadbeef", "1234567",
                 "docs/PAPER_NOTES.md", "errata"):
        assert not _history_mentions(Path("x.py"), text), text
    assert (REPO / "docs" / "BENCHMARKS.md").is_file() and _history_mentions(
        Path("docs/BENCHMARKS.md"), (REPO / "docs" / "BENCHMARKS.md").read_text())


def test_no_issue_run_or_commit_references_outside_the_history():
    """Guides, README, docstrings, comments and tests speak to users: what and why, not which
    issue or benchmark run it came from (that is docs/BENCHMARKS.md and CHANGELOG.md)."""
    found = [hit for rel, text in _text_files() for hit in _history_mentions(rel, text)]
    assert not found, "history outside docs/BENCHMARKS.md and CHANGELOG.md:\n" + "\n".join(found)


def _parsers(parser: argparse.ArgumentParser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_no_history_in_the_help():
    """Every ``drake-crane ... --help`` text, as argparse formats it."""
    found = [f"{p.prog}: {m.group(0)!r}" for p in _parsers(cli._parser()) for m in HISTORY.finditer(p.format_help())]
    assert not found, found


#: ``docs/PLANNING.md, "Long plans"``: a page and the start of one of its headings
CITATION = re.compile(r'(?:docs/)?([A-Z_]+)\.md[,:]?\s+"([^"]+?)"')


def test_every_cited_section_exists():
    """A docstring, comment, test or page that cites a section of a page by name (as
    ``docs/PLANNING.md, "Long plans"``) names the start of one of that page's headings."""
    headings = {p.stem: [" ".join(h.split()) for h in re.findall(r"^#+\s+(.*)$", FENCE.sub("", p.read_text()), re.M)]
                for p in (REPO / "docs").glob("*.md")}
    sources = [*REPO.glob("drake_crane/**/*.py"), *REPO.glob("tests/*.py"), *REPO.glob("examples/**/*.py"), *DOCS]
    stale = []
    for path in sources:
        text = re.sub(r"\s*\n\s*(?:#\s*)?", " ", path.read_text())  # citations wrap across comment lines
        for page, section in CITATION.findall(text):
            if page in headings and not any(h.lower().startswith(section.lower()) for h in headings[page]):
                stale.append(f"{path.relative_to(REPO)}: {page}.md \"{section}\"")
    assert not stale, "citations of sections that do not exist:\n" + "\n".join(stale)
