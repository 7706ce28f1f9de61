"""The committed documents link only to files that exist."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def local_links(markdown: Path):
    for target in LINK.findall(markdown.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue  # a web address or an anchor
        yield target.split("#")[0]


DOCUMENTS = sorted(RESULTS.rglob("*.md")) + [ROOT / "README.md"]


@pytest.mark.parametrize("markdown", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_linked_file_exists(markdown):
    missing = [t for t in local_links(markdown) if not (markdown.parent / t).exists()]
    assert not missing, f"{markdown.relative_to(ROOT)} links to missing files: {missing}"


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
