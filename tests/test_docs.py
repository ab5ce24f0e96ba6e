"""The code blocks of the docs run, and print what the pages say they print.

Every fenced ``python`` block of ``docs/**/*.md`` and ``README.md`` is a test, run in a fresh
namespace inside a temporary folder (blocks that only include an example, ``--8<--``, are the
examples' own tests in ``tests/test_examples.py``).

**Stating the output.** A fenced block opened with ```` ```text title="Output" ```` right after
a python block (blank lines between them allowed) is what that block prints; the test compares
it with doctest's rules: ``...`` matches anything (within a line or across lines), and runs of
whitespace compare equal.

**Fast, slow, skipped.** A block runs in the slow tier (``pytest -m slow``) unless the page marks
it fast, so that a new block cannot lengthen the default run. The marker is an HTML comment
(invisible on the site) on the line right before the block's fence:

* ``<!-- docs-test: fast -->``: in the default run (a few seconds at most);
* ``<!-- docs-test: subprocess -->``: in a fresh interpreter, as ``python -c`` (a block that
  starts worker processes, which would re-import the test runner otherwise);
* ``<!-- docs-test: skip REASON -->``: not run; the reason is the skip message.

Markers combine: ``<!-- docs-test: fast subprocess -->``.
"""

from __future__ import annotations

import contextlib
import doctest
import io
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "README.md"]

_FENCE = re.compile(
    r"(?:^<!--\s*docs-test:(?P<marks>[^>]*?)-->\n)?"
    r"^```python[^\n]*\n(?P<code>.*?)^```[ \t]*\n"
    r"(?:(?:[ \t]*\n)*^```text[^\n]*title=\"Output\"[^\n]*\n(?P<output>.*?)^```)?",
    flags=re.S | re.M,
)
_CHECKER = doctest.OutputChecker()
_OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


@dataclass(frozen=True)
class Block:
    """One python block of a page."""

    page: str
    index: int
    line: int
    code: str
    output: str | None
    marks: tuple[str, ...]

    @property
    def id(self) -> str:
        return f"{self.page}#{self.index}"


def blocks(text: str, page: str = "page.md") -> list[Block]:
    """The python blocks of a page's ``text``, with their stated output and markers."""
    out = []
    for i, m in enumerate(_FENCE.finditer(text)):
        marks = tuple((m.group("marks") or "").split())
        line = text.count("\n", 0, m.start("code"))
        out.append(Block(page, i, line, m.group("code"), m.group("output"), marks))
    return out


def _collect() -> list[pytest.param]:
    params = []
    for path in PAGES:
        rel = path.relative_to(ROOT).as_posix()
        for b in blocks(path.read_text(encoding="utf-8"), rel):
            if b.code.lstrip().startswith("--8<--"):
                continue  # an example included whole: tests/test_examples.py runs it
            marks: list[pytest.MarkDecorator] = []
            if "fast" not in b.marks:
                marks.append(pytest.mark.slow)
            if "skip" in b.marks:
                reason = " ".join(b.marks[b.marks.index("skip") + 1 :]) or "marked skip"
                marks.append(pytest.mark.skip(reason=reason))
            params.append(pytest.param(b, id=b.id, marks=marks))
    return params


def _run(block: Block) -> str:
    """What the block prints."""
    if "subprocess" in block.marks:
        proc = subprocess.run(
            [sys.executable, "-c", block.code],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, f"{block.id} failed:\n{proc.stdout}\n{proc.stderr}"
        return proc.stdout
    # the block's line numbers in tracebacks are the page's
    code = compile("\n" * block.line + block.code, block.page, "exec")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(code, {"__name__": "__docs__"})
    return buf.getvalue()


@pytest.mark.parametrize("block", _collect())
def test_docs_block(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    printed = _run(block)
    if block.output is not None:
        assert _CHECKER.check_output(block.output, printed, _OPTIONS), (
            f"{block.id} (line {block.line + 1}) printed\n{printed}\nbut the page says\n"
            f"{block.output}"
        )


def test_blocks_parse_code_output_and_markers() -> None:
    text = (
        "intro\n\n<!-- docs-test: fast subprocess -->\n```python\nprint(1)\n```\n\n"
        '```text title="Output"\n1\n```\n\n```python\nx = 2\n```\n\n```text\nnot output\n```\n'
    )
    first, second = blocks(text)
    assert (first.code, first.output, first.marks) == ("print(1)\n", "1\n", ("fast", "subprocess"))
    assert first.line == 4 and text.splitlines()[first.line] == "print(1)"
    assert (second.code, second.output, second.marks) == ("x = 2\n", None, ())


def test_output_checker_rules() -> None:
    assert _CHECKER.check_output("a [ 1 2]\n...\nend\n", "a [ 1  2]\nb\nc\nend\n", _OPTIONS)
    assert not _CHECKER.check_output("[30, 270]\n", "[16, 284]\n", _OPTIONS)


def test_every_page_with_python_has_blocks_collected() -> None:
    ids = {p.id for p in _collect()}
    for path in PAGES:
        text = path.read_text(encoding="utf-8")
        n = len(re.findall(r"^```python", text, flags=re.M))
        rel = path.relative_to(ROOT).as_posix()
        found = len(blocks(text, rel))
        assert found == n, f"{rel}: {n} python fences, {found} parsed"
        assert all(f"{rel}#{i}" in ids or "--8<--" in text for i in range(found))


#: A document the project once cited but does not ship (written in two parts so that this
#: file does not cite it either).
_OUTSIDE = re.compile("|".join(["DESIGN" + r"\.md", "DESIGN" + " §", "/work/" + "shared"]))


def _project_files() -> list[Path]:
    """The repository's text files: git's list when there is one, else the source folders."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        files = [ROOT / line for line in out.splitlines()]
    except (OSError, subprocess.CalledProcessError):
        folders = ("mf_gym", "mf_agents", "tests", "docs", "examples", "benchmarks")
        files = [p for d in folders for p in (ROOT / d).rglob("*")]
        files += list(ROOT.glob("*.md")) + list(ROOT.glob("*.toml")) + list(ROOT.glob("*.yml"))
    suffixes = {".py", ".md", ".toml", ".yml", ".yaml", ".txt", ".cfg", ".ini"}
    return [p for p in files if p.suffix in suffixes and p.is_file()]


def test_no_file_cites_a_document_outside_the_repository() -> None:
    hits = []
    for path in _project_files():
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines()):
            if _OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n + 1}: {line.strip()}")
    assert not hits, "cite docs/ (e.g. docs/algorithms.md) instead:\n" + "\n".join(hits)


def test_readme_links_resolve() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    missing = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        if not (ROOT / target.split("#")[0]).exists():
            missing.append(target)
    assert not missing, f"README.md links to files that do not exist: {missing}"
