"""The committed documents link only to files (and headings) that exist, and show only
code that the tests run."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
EXAMPLES = ROOT / "examples"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.M | re.S)
HEADING = re.compile(r"^#{1,6} +(.+?) *#* *$", re.M)


def links(markdown: Path):
    """``(file, anchor)`` of every local link of ``markdown`` (``file`` empty for the same
    page, ``anchor`` empty when there is none); web addresses are not local."""
    for target in LINK.findall(FENCE.sub("", markdown.read_text())):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        file, _, anchor = target.partition("#")
        yield file, anchor


def local_links(markdown: Path):
    for file, _ in links(markdown):
        if file:
            yield file


def slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces to
    hyphens (``Teach the robot: `dempref serve` `` -> ``teach-the-robot-dempref-serve``)."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(markdown: Path) -> set[str]:
    """The anchors of a page's headings (a repeated heading gets ``-1``, ``-2``...)."""
    seen: dict[str, int] = {}
    found = set()
    for heading in HEADING.findall(FENCE.sub("", markdown.read_text())):
        base = slug(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        found.add(base if n == 0 else f"{base}-{n}")
    return found


DOCUMENTS = sorted(RESULTS.rglob("*.md")) + sorted((ROOT / "docs").glob("*.md"))
DOCUMENTS += [ROOT / "README.md"]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
"""The README and the docs pages (the results' reports are written by the experiments)."""


@pytest.mark.parametrize("markdown", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_linked_file_exists(markdown):
    missing = [t for t in local_links(markdown) if not (markdown.parent / t).exists()]
    assert not missing, f"{markdown.relative_to(ROOT)} links to missing files: {missing}"


@pytest.mark.parametrize("markdown", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_linked_heading_exists(markdown):
    missing = []
    for file, anchor in links(markdown):
        target = (markdown.parent / file) if file else markdown
        if anchor and target.suffix == ".md" and target.is_file():
            if anchor not in anchors(target):
                missing.append(f"{file}#{anchor}")
    assert not missing, f"{markdown.relative_to(ROOT)} links to missing headings: {missing}"


@pytest.mark.parametrize("markdown", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_example_shown_is_a_file_the_tests_run(markdown):
    """A ```python block of a page is a piece of an examples/*.py file, which
    tests/test_examples.py runs; a block that is only a signature is marked ```text."""
    examples = [p.read_text() for p in EXAMPLES.glob("*.py")]
    blocks = re.findall(r"^```python\n(.*?)^```", markdown.read_text(), flags=re.M | re.S)
    stray = [b.splitlines()[0] for b in blocks if not any(b.strip() in e for e in examples)]
    assert not stray, f"{markdown.relative_to(ROOT)} shows code no example holds: {stray}"


def test_anchors_are_githubs():
    assert slug("Teach the robot in your browser: `dempref serve`") == (
        "teach-the-robot-in-your-browser-dempref-serve"
    )
    assert slug("Domains (`dempref.domains`)") == "domains-demprefdomains"
    assert slug('Demonstrations and "what the robot would do"') == (
        "demonstrations-and-what-the-robot-would-do"
    )


def test_the_link_finder_sees_anchors_and_skips_code(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# A b\n## A b\n[x](other.md#c-d) [y](#a-b-1)\n```\n[z](gone.md)\n```\n")
    assert list(links(page)) == [("other.md", "c-d"), ("", "a-b-1")]
    assert anchors(page) == {"a-b", "a-b-1"}


def test_every_experiment_folder_has_its_raw_data():
    folders = [p.parent for p in RESULTS.glob("*/report.md")]
    assert folders, "docs/results holds no experiment folder"
    assert (RESULTS / "README.md").is_file(), "docs/results has no table of the claims"
    for folder in folders:
        for name in ("results.csv", "summary.json"):
            assert (folder / name).is_file(), f"{folder.name} has no {name}"


def test_the_link_finder_sees_images_and_files(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("![a](fig.png) and [raw](data/results.csv) and [web](https://x.org/a)")
    assert list(local_links(page)) == ["fig.png", "data/results.csv"]
