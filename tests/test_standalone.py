"""The repository stands alone: no path of a development machine, no reference to a file
that is not in it.

The rules, applied to every file that git tracks (``git ls-files``), binaries skipped (a
file with a NUL byte or that is not UTF-8):

1. **No path of a development machine.** An absolute path fails when it leads into one
   of the places where a person's or a machine's own files live: the working folders
   ``work``, ``scratch``, ``mnt`` and ``srv``, the temporary folder ``tmp``, ``root``, a
   home folder ``home/<name>`` or ``Users/<name>``, macOS's ``private/...`` and
   ``var/folders``, or a Windows drive's ``Users``. Allowed: the paths of installed
   software, the same on every machine the project supports (``usr``:
   ``/usr/bin/chromium``; ``dev``: ``/dev/null``; ``etc``, ``bin``, ``opt``, ``proc``); the
   bare name of such a folder, which names no file in it (a test that no message shows
   ``/tmp``); a home folder written as ``~``; and paths inside a web address or after
   another path segment (``/api/.../root``).
2. **Every Markdown link of a tracked ``*.md`` file names a file that exists,** relative to
   the Markdown file (``/...`` relative to the repository). Web addresses, ``mailto:`` and
   in-page anchors are not files; fenced code blocks are not links.
3. **Every file name of the repository mentioned in a text file exists.** A mention is a
   word ending in a file extension that starts at a folder of the repository (``docs/``,
   ``src/``, ``tests/`` ... or a subpackage of ``src/dempref``: ``domains/tosser.xml``), or
   a bare upper-case Markdown name (``README.md``); it must exist relative to the
   repository, to the mentioning file's folder or to ``src/dempref``. Placeholders of a
   command line (``FILE.md``, ``DIR/README.md``) and other projects' files
   (``envs/fetch/reach.py``) are not mentions.

Each rule is a small pure function, tested below on inputs made to break it.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path("src") / "dempref"

# ----- rule 1: paths of a development machine --------------------------------------------------
_BEFORE = r"(?<![\w.~/\\:$%-])"  # the start of a path, not a segment of a longer one
_PLACES = r"(?:work|scratch|mnt|srv|tmp|root|private/(?:var|tmp|etc)|var/(?:folders))"
MACHINE_PATH = re.compile(
    _BEFORE
    + r"(?:/"
    + _PLACES
    + r"/[\w.~$-]"  # something inside one of those folders
    + r"|/(?:home|Users)/[\w.-]"  # a person's home folder
    + r"|[A-Za-z]:\\(?:Users|Documents and Settings)\\"
    + r")[^\s\"'`)\]>]*",
    re.MULTILINE,
)


def machine_paths(text: str) -> list[str]:
    """The absolute paths of a development machine in ``text`` (rule 1), in order."""
    return [match.group(0) for match in MACHINE_PATH.finditer(text)]


# ----- rule 2: Markdown links -------------------------------------------------------------------
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(`{3,}|~{3,}).*?^\1", re.MULTILINE | re.DOTALL)


def link_targets(markdown: str) -> list[str]:
    """The local file targets of the links and images of ``markdown`` (anchors dropped)."""
    targets = []
    for target in LINK.findall(FENCE.sub("", markdown)):
        if re.match(r"[A-Za-z][\w+.-]*:", target) or target.startswith("#"):
            continue  # a web address, mailto: ... or an anchor of the same page
        targets.append(unquote(target.split("#")[0]))
    return targets


def missing_links(markdown: str, folder: Path, root: Path) -> list[str]:
    """Link targets of ``markdown``, a file in ``folder``, that do not exist (rule 2)."""
    missing = []
    for target in link_targets(markdown):
        base = root if target.startswith("/") else folder
        if not (base / target.lstrip("/")).exists():
            missing.append(target)
    return missing


# ----- rule 3: file names mentioned in text -----------------------------------------------------
EXTENSIONS = "md|py|xml|json|jsonl|toml|npz|csv|js|html|css|txt|yml|yaml|cfg|png|gif|mp4"
MENTION = re.compile(r"(?<![\w./\\-])((?:\.?[\w-]+/)*[\w.-]*\w\.(?:" + EXTENSIONS + r"))(?![\w/-])")
UPPER_MARKDOWN = re.compile(r"[A-Z][A-Z0-9_-]*\.md")
PLACEHOLDERS = {"FILE", "DIR", "OUT", "PATH", "NAME"}
"""Capitalized argument names of a command line, not files."""


def repository_folders(root: Path) -> set[str]:
    """First path components that name a folder of the repository: its top-level folders and
    the subpackages of ``src/dempref``."""
    folders = {p.name for p in root.iterdir() if p.is_dir() and p.name != ".git"}
    package = root / PACKAGE
    if package.is_dir():
        folders |= {p.name for p in package.iterdir() if p.is_dir() and p.name != "__pycache__"}
    return folders


def mentioned_files(text: str, folders: set[str]) -> list[str]:
    """The repository files that ``text`` names (rule 3), in order."""
    found = []
    for name in MENTION.findall(text):
        first = name.split("/")[0]
        if first in PLACEHOLDERS or Path(name).stem in PLACEHOLDERS:
            continue
        if ("/" in name and first in folders) or UPPER_MARKDOWN.fullmatch(name):
            found.append(name)
    return found


def missing_mentions(text: str, folder: Path, root: Path, folders: set[str]) -> list[str]:
    """Files named in ``text``, a file in ``folder``, that exist nowhere they could mean."""
    bases = (root, folder, root / PACKAGE)
    return [
        name
        for name in mentioned_files(text, folders)
        if not any((base / name).exists() for base in bases)
    ]


# ----- the repository ---------------------------------------------------------------------------
def is_text(data: bytes) -> bool:
    """Whether ``data`` is a text file's content: no NUL byte, valid UTF-8."""
    if b"\0" in data:
        return False
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def tracked_text_files(root: Path) -> dict[Path, str]:
    """The text of every tracked text file, by path relative to ``root``."""
    try:
        listing = subprocess.run(
            ["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    texts = {}
    for name in listing.decode().split("\0"):
        path = root / name
        if not name or not path.is_file():  # deleted in the working tree
            continue
        data = path.read_bytes()
        if is_text(data):
            texts[Path(name)] = data.decode("utf-8")
    return texts


@pytest.fixture(scope="module")
def texts():
    found = tracked_text_files(ROOT)
    assert Path("README.md") in found, "git lists no README.md: not this repository?"
    return found


def test_no_tracked_file_names_a_path_of_a_development_machine(texts):
    offenders = {str(path): paths for path, text in texts.items() if (paths := machine_paths(text))}
    assert not offenders, (
        f"paths of a development machine (write a path relative to the repository, or name "
        f"the place in words): {offenders}"
    )


def test_every_markdown_link_names_a_file_of_the_repository(texts):
    offenders = {
        str(path): missing
        for path, text in texts.items()
        if path.suffix == ".md" and (missing := missing_links(text, ROOT / path.parent, ROOT))
    }
    assert not offenders, f"Markdown links to files that do not exist: {offenders}"


def test_every_repository_file_a_text_mentions_exists(texts):
    folders = repository_folders(ROOT)
    offenders = {
        str(path): missing
        for path, text in texts.items()
        if path.suffix not in {".csv", ".json"}  # data, not prose
        and (missing := missing_mentions(text, ROOT / path.parent, ROOT, folders))
    }
    assert not offenders, f"mentions of files that are not in the repository: {offenders}"


def test_the_documentation_of_the_model_and_domains_exists():
    for name in ("model.md", "domains.md"):
        assert (ROOT / "docs" / name).is_file(), f"docs/{name} is missing"


# ----- the rules on inputs made to break them -----------------------------------------------
# Paths and names are assembled from pieces so that this file does not itself hold one.
SLASH = "/"


@pytest.mark.parametrize(
    "path",
    [
        SLASH + "work/elsewhere/notes.md",
        SLASH + "tmp/run-3/out.json",
        SLASH + "root/.cache/dempref",
        SLASH + "home/alice/dempref/README.md",
        SLASH + "Users/bob/code",
        SLASH + "private/var/folders/x1/T/cache",
        SLASH + "var/folders/x1/T",
        SLASH + "mnt/data/queries.npz",
        "C:\\Users\\carol\\dempref",
    ],
)
def test_machine_paths_are_found(path):
    for text in (path, f"see {path} for more", f'CACHE = "{path}"', f"(`{path}`)"):
        assert machine_paths(text) == [path], text


@pytest.mark.parametrize(
    "text",
    [
        'CHROMIUM = "' + SLASH + 'usr/bin/chromium"',
        "apt-get install chromium >" + SLASH + "dev/null",
        SLASH + "etc/passwd, " + SLASH + "opt/conda/bin, " + SLASH + "bin/sh",
        "https://example.org" + SLASH + "home/alice/page",
        "~" + SLASH + ".cache/dempref",
        "GET " + SLASH + "api/sessions/" + SLASH + "root" + SLASH + "tmp",
        "workers" + SLASH + "tmpfile and " + SLASH + "workshop",
        "relative/tmp" + SLASH + "file.txt",
        "no message shows " + SLASH + "tmp or " + SLASH + "work/",  # the folders, not a file
    ],
)
def test_legitimate_paths_are_allowed(text):
    assert machine_paths(text) == []


def test_missing_link_targets_are_found(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "here.md").write_text("x")
    (tmp_path / "fig.png").write_bytes(b"")
    page = (
        "[ok](here.md) [anchor](here.md#top) ![img](../fig.png) [root](/fig.png)\n"
        "[gone](gone.md) ![lost](img/lost.png) [web](https://x.org/a.md) [mail](mailto:a@b)\n"
        '[same page](#section) [spaced](<with%20space.md>) [titled](there.md "a title")\n'
        "```\n[in code](code.md)\n```\n"
    )
    missing = missing_links(page, tmp_path / "docs", tmp_path)
    assert missing == ["gone.md", "img/lost.png", "with space.md", "there.md"]


def test_missing_mentions_are_found(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "model.md").write_text("x")
    (tmp_path / "src" / "dempref" / "domains").mkdir(parents=True)
    (tmp_path / "src" / "dempref" / "domains" / "lds.py").write_text("x")
    (tmp_path / "README.md").write_text("x")
    (tmp_path / "tests").mkdir()
    folders = repository_folders(tmp_path)
    assert {"docs", "src", "domains"} <= folders
    spec, domains, foo, gone = (
        "SPEC" + ".md",
        "DOMAINS" + ".md",
        "docs/foo" + ".md",
        "tests/gone" + ".py",
    )
    text = (
        "See docs/model.md and README.md, domains/lds.py and src/dempref/domains/lds.py.\n"
        f"The math is in {spec} and {domains}, the domains in {foo};\n"
        f"# a comment that names {gone}\n"
        "Not ours: envs/fetch/reach.py, report.md, docs/results/*/report.md,\n"
        'f"docs/{name}.md", --out FILE.md, DIR/README.md, www.example.org/docs/x.md.\n'
    )
    assert missing_mentions(text, tmp_path, tmp_path, folders) == [spec, domains, foo, gone]


def test_binaries_are_not_text():
    assert is_text("Φ(ξ) · w".encode())
    assert not is_text(b"\x89PNG\r\n\x1a\n\0\0")
    assert not is_text(b"\xff\xfe not utf-8")
