"""The documentation a user reads: links resolve, examples load, conventions are stated.

Every relative link (and its #anchor) in README.md and docs/*.md must name a file of the
repository (and a heading in it); every ```yaml block of the docs must load (a scenario
through the scenario loader); the file formats state the angle convention.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from drake_crane.scenario import scenario_from_text

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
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
    """`docs/X.md`, `../paper/ERRATA.md`, `examples/tutorial.ipynb`: a path written as code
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
