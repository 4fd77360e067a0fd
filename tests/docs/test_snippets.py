"""Every tutorial and how-to snippet runs as written.

Each ```` ```bash ```` and ```` ```python ```` block of ``docs/tutorial.md`` and
``docs/how-to/*.md`` is run, in page order, in a fresh working folder per page
(``.venv`` linked in, ``examples/``, ``studies/``, ``benchmarks/`` and
``scripts/`` copied, ``.venv/bin`` first on ``PATH``, no display): bash through
``bash -c`` with ``set -euo pipefail``, Python as a script file with the venv's
interpreter, each with a time limit. A block whose fence names a file
(```` ```toml title="my_batch.toml" ````) is not run but written to that path,
so later blocks can use it. A block that cannot run here (a cluster of several
machines, a server that never returns, a package to download) is preceded by
``<!-- not-run: REASON -->`` and reported as skipped with that reason. Once a
block of a page fails, the page's later blocks are skipped: they build on it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

pytestmark = pytest.mark.sumo

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAGES = [DOCS / "tutorial.md", *sorted((DOCS / "how-to").glob("*.md"))]
#: Folders of the repository a snippet may run scripts from.
COPIED = ("examples", "studies", "benchmarks", "scripts")
RUN_LANGUAGES = ("bash", "python")
BLOCK_TIMEOUT_S = 300

FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})(?P<info>[^\n`]*)\n"
                   r"(?P<code>.*?)^(?P=indent)(?P=fence)[ \t]*$", re.M | re.S)
NOT_RUN = re.compile(r"<!--\s*not-run:\s*(?P<reason>.+?)\s*-->\s*$", re.S)
TITLE = re.compile(r'title="(?P<path>[^"]+)"')


@dataclass(frozen=True)
class Block:
    page: Path
    number: int  # 1-based among the page's blocks that run or write a file
    line: int
    language: str
    code: str
    writes: str | None  # the file a titled block is saved as
    not_run: str | None  # why it cannot run here

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(DOCS)}:{self.number}@L{self.line}"


def page_blocks(page: Path) -> list[Block]:
    """The page's runnable and file-writing fenced blocks, in order."""
    text = page.read_text(encoding="utf-8")
    found = []
    for match in FENCE.finditer(text):
        info = match["info"].strip()
        language = info.split()[0].lstrip(".").lower() if info else ""
        title = TITLE.search(info)
        if language not in RUN_LANGUAGES and title is None:
            continue
        before = text[:match.start()].rstrip()
        marker = NOT_RUN.search(before[before.rfind("\n<!--") + 1:] if "<!--" in before else "")
        code = "\n".join(line.removeprefix(match["indent"])
                         for line in match["code"].splitlines())
        found.append(Block(page, len(found) + 1, text.count("\n", 0, match.start()) + 1,
                           language, code + "\n", title["path"] if title else None,
                           marker["reason"] if marker else None))
    return found


BLOCKS = [block for page in PAGES for block in page_blocks(page)]


def test_every_page_has_snippets_and_only_the_few_unrunnable_are_marked():
    for page in PAGES:
        blocks = page_blocks(page)
        assert any(b.not_run is None and b.writes is None for b in blocks), \
            f"{page.name}: no block runs"
    unrunnable = [b.id for b in BLOCKS if b.not_run]
    assert len(unrunnable) <= 8, f"so many blocks not run: {unrunnable}"


class PageRun:
    """One working folder per page; the blocks of a page run in order in it."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.failed: str | None = None
        venv = ROOT / ".venv"
        if not (venv / "bin" / "lanesim").exists():
            venv = Path(sys.prefix)  # the environment running these tests
        (folder / ".venv").symlink_to(venv, target_is_directory=True)
        for name in COPIED:
            shutil.copytree(ROOT / name, folder / name,
                            ignore=shutil.ignore_patterns("__pycache__"))
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYTHONPATH", "COLUMNS")}
        self.env["PATH"] = f"{folder / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}"
        self.env["MPLBACKEND"] = "Agg"


@pytest.fixture(scope="module")
def page_runs(tmp_path_factory):
    """The :class:`PageRun` of a page, made when its first block runs."""
    runs: dict[Path, PageRun] = {}

    def of(page: Path) -> PageRun:
        if page not in runs:
            runs[page] = PageRun(tmp_path_factory.mktemp(page.stem))
        return runs[page]

    return of


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_snippet_runs_as_written(block: Block, page_runs):
    if block.not_run:
        pytest.skip(f"not run: {block.not_run}")
    run = page_runs(block.page)
    if run.failed:
        pytest.skip(f"an earlier block of this page failed ({run.failed})")
    if block.writes:
        target = run.folder / block.writes
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(block.code, encoding="utf-8")
        return
    if block.language == "bash":
        command = ["bash", "-c", "set -euo pipefail\n" + block.code]
    else:
        script = run.folder / f"_snippet_{block.number}.py"
        script.write_text(block.code, encoding="utf-8")
        command = [str(run.folder / ".venv" / "bin" / "python"), script.name]
    started = time.monotonic()
    try:
        result = subprocess.run(command, cwd=run.folder, env=run.env, capture_output=True,
                                text=True, timeout=BLOCK_TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        run.failed = block.id
        pytest.fail(f"{block.id} ran past {BLOCK_TIMEOUT_S} s:\n{block.code}")
    if result.returncode != 0:
        run.failed = block.id
        output = (result.stdout + result.stderr)[-6000:]
        pytest.fail(f"{block.id} exited {result.returncode} after "
                    f"{time.monotonic() - started:.0f} s:\n{block.code}\n--- output ---\n{output}")
