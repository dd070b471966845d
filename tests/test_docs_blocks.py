"""Every shell block of the tutorial and the how-to guides runs as written, or says in its first line why it does not.

The pages are ``docs/tutorial.md`` and ``docs/howto/*.md``, with the README blocks they pull in through MyST's
``{include}`` (``:start-after:`` / ``:end-before:`` markers) resolved, so a block is checked where the reader sees it.
Fenced blocks only (also inside other directives); the pages hold no indented code blocks.
Python blocks are run by ``tests/test_readme_python.py``; this test takes the shell blocks (``bash``, ``sh``, ``shell``,
``console`` and blocks without a language) and refuses a block of a language it does not know.

**The marker.** A block the tests do not run starts with a shell comment naming the reason::

    # not run by the tests: needs a real cell
    # not run by the tests: runs until stopped (a server; tests/test_teaching.py starts and stops it)
    # not run by the tests: takes too long for CI (1708 s on 2 workers); tests/test_sweep.py runs small sweeps

A comment inside the block, rather than a MyST comment (``% ...``) or a ``:class:`` before it, because the reader sees
it beside the command it is about, it renders the same on the site and on GitHub (the README's blocks are included,
and GitHub would print a ``%`` line as text), it travels with the block through an ``{include}``, and a reader who
pastes the block runs the same commands. A server's and a long run's reason must name the test file that runs a
stopped or smaller equivalent, and a long run's must say how long it takes.

**Running.** Each other block runs in a fresh temporary folder as its working directory, in which ``.venv`` (the
interpreter's environment that runs these tests, ``sys.prefix``) and ``assets`` (the checkout's) are symbolic links, since
the blocks name ``.venv/bin/cubecal`` and ``assets/...`` relative to the checkout. The block goes to ``bash`` with
``set -eo pipefail``, so a failing line fails it; it must exit 0, and afterwards every relative path it names must exist (the
inputs were there; the others are the outputs it promised).

**Demos.** No block runs a twin demo of its own. A line ``cubecal demo ARGS --out X`` (``X`` by default
``cubecal-demo``) is satisfied by the session's identical run of ``cubecal demo ARGS`` (``tests/_twin_cache.demo_run``,
``--camera`` added with the parser's default when ARGS has none), whose folder is copied to ``X``; and a block that
reads ``cubecal-demo/`` without making it (the tutorial, after the README's ``cubecal demo``) gets the default demo's
folder there. That run must be one that another test makes anyway (``SESSION_DEMOS``), so that it costs nothing extra;
a block naming any other demo fails, and must be changed or marked. The session's demos write no recording
(``recording.rrd``, ``summary.png``); a block that needs them fails on the path check.
"""

from __future__ import annotations

import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from sim.cli.commands import build_parser

from _twin_cache import ZIVID_CAPTURES_GROUP, demo_run

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [DOCS / "tutorial.md", *sorted((DOCS / "howto").glob("*.md"))]

SHELL_LANGUAGES = {"", "bash", "sh", "shell", "console"}
#: Blocks that are not commands: Python (run by tests/test_readme_python.py) and the contents of files or of output.
OTHER_LANGUAGES = {"python", "text", "toml", "yaml", "json", "csv"}
MARKER = re.compile(r"#\s*not run by the tests:\s*(?P<reason>.*)")
REASONS = ("needs a real cell", "runs until stopped", "takes too long for CI")
#: A reason that must name the test which runs a stopped or smaller equivalent.
NAMES_A_TEST = ("runs until stopped", "takes too long for CI")
DURATION = re.compile(r"\b\d+(\.\d+)? ?(s|min|h|hours?|minutes?)\b")

_DEMO_DEFAULTS = build_parser().parse_args(["demo"])
DEFAULT_CAMERA, DEFAULT_DEMO_OUT = _DEMO_DEFAULTS.camera, _DEMO_DEFAULTS.out  # zivid-one-plus-m, cubecal-demo
#: The ``cubecal demo`` cases a block may use (``demo_run`` arguments), each made by another test of the suite, so that
#: a block reading one costs no twin run: case -> (the test that makes it, the marks that put a block reading it beside it).
#: A case made only by a slow test makes the block's test slow too, so that ``-m 'not slow'`` does not run that demo for it.
SESSION_DEMOS = {
    ("--camera", "zivid-one-plus-m"): ("tests/test_golden.py::test_demo_prints_the_golden_numbers[zivid-one-plus-m]", ()),
    ("--camera", "zivid-one-plus-m", "--captures", "4"): (
        "tests/test_golden.py::test_captures_demo_is_golden[zivid-one-plus-m-kabsch] (slow)",
        (pytest.mark.slow, pytest.mark.xdist_group(ZIVID_CAPTURES_GROUP))),
}
RUN_TIMEOUT_S = 600


@dataclass(frozen=True)
class Block:
    """One fenced block as the reader sees it: where it is (``page:line``, and the page that includes it), its language
    and its text (for ``console``, the commands after ``$ `` alone)."""

    where: str
    language: str
    text: str


_FENCE = re.compile(r"^ {0,3}(?P<fence>`{3,}|~{3,})(?P<info>.*)$")


def _fenced(lines: list[str]):
    """(first line index, info string, body lines) of each top-level fenced block of Markdown ``lines``."""
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m or (m["fence"][0] == "`" and "`" in m["info"]):
            i += 1
            continue
        fence, start = m["fence"], i
        close = re.compile(rf"^ {{0,3}}{re.escape(fence[0])}{{{len(fence)},}}\s*$")
        i += 1
        while i < len(lines) and not close.match(lines[i]):
            i += 1
        yield start, m["info"].strip(), lines[start + 1:i]
        i += 1


def _include(argument: str, options: dict[str, str], source: Path) -> tuple[Path, str, int]:
    """The file an ``{include}`` names, the part of it between its markers, and that part's first line (0-based)."""
    path = (source.parent / argument).resolve()
    text = path.read_text()
    start = 0
    if "start-after" in options:
        at = text.index(options["start-after"])
        start = at + len(options["start-after"])
    end = text.index(options["end-before"], start) if "end-before" in options else len(text)
    return path, text[start:end], text.count("\n", 0, start)


def page_blocks(text: str, source: Path, *, offset: int = 0, included_by: str = "") -> list[Block]:
    """The fenced code blocks of a MyST page's ``text`` (read from ``source``), ``{include}``s resolved, in page order.
    Other directives' bodies are searched too (a block inside a note); their own text is not a code block."""
    rel = source.relative_to(ROOT) if source.is_relative_to(ROOT) else source
    blocks = []
    for start, info, body in _fenced(text.splitlines()):
        where = f"{rel}:{offset + start + 1}{included_by}"
        directive = re.match(r"\{([\w-]+)\}\s*(.*)", info)
        options = {}
        while directive and body and re.match(r"^:[\w-]+:", body[0]):
            key, _, value = body.pop(0)[1:].partition(":")
            options[key] = value.strip()
        if directive and directive[1] == "include":
            path, part, first = _include(directive[2], options, source)
            blocks += page_blocks(part, path, offset=first, included_by=f" (included by {where})")
        elif directive and directive[1] in ("code-block", "code", "sourcecode"):
            blocks.append(_block(where, directive[2], body))
        elif directive:
            blocks += page_blocks("\n".join(body), source, offset=offset + start + 1 + len(options), included_by=included_by)
        else:
            blocks.append(_block(where, info.split()[0] if info else "", body))
    return blocks


def _block(where: str, language: str, body: list[str]) -> Block:
    language = language.strip().lower()
    if language == "console":
        body = [line[2:] for line in body if line.startswith("$ ")]
    return Block(where, language, "\n".join(body) + "\n")


def _commands(text: str) -> list[list[str]]:
    """The block's commands, continuation lines joined, each as shell words (comments dropped)."""
    joined = re.sub(r"\\\n", " ", text)
    return [words for line in joined.splitlines() if (words := shlex.split(line, comments=True))]


def _is_demo(words: list[str], at: int) -> bool:
    return Path(words[at]).name == "cubecal" and words[at + 1:at + 2] == ["demo"]


def _demo_lines(text: str) -> tuple[dict[str, tuple[str, ...]], str, list[str]]:
    """The folders the block's ``cubecal demo`` lines write -> their session case, the script without those lines, and
    the lines that run a demo inside another command (which this test cannot serve)."""
    demos, kept, embedded = {}, [], []
    for line in re.sub(r"\\\n", " ", text).splitlines():
        words = shlex.split(line, comments=True)
        if words and _is_demo(words, 0) and not set(words) & {"&&", "||", ";", "|"}:
            args, out = [w for w in words[2:] if not w.startswith("--out=")], next((w[6:] for w in words if w.startswith("--out=")), DEFAULT_DEMO_OUT)
            if "--out" in args:
                k = args.index("--out")
                out = args[k + 1]
                del args[k:k + 2]
            if "--camera" not in args:
                args = ["--camera", DEFAULT_CAMERA, *args]
            demos[out] = tuple(args)
            kept.append(f"# {line.strip()}  (served from the session's demo)")
        else:
            embedded += [line.strip()] if any(_is_demo(words, k) for k in range(len(words))) else []
            kept.append(line)
    if f"{DEFAULT_DEMO_OUT}/" in text and DEFAULT_DEMO_OUT not in demos:  # the README's `cubecal demo`, run before
        demos[DEFAULT_DEMO_OUT] = ("--camera", DEFAULT_CAMERA)
    return demos, "\n".join(kept) + "\n", embedded


def _paths(text: str) -> list[str]:
    """The relative paths a block names (words with a ``/``, outside ``.venv/``), in order."""
    named = [w for words in _commands(text) for w in words if "/" in w and not w.startswith(("-", "/", ".venv/")) and "://" not in w]
    return list(dict.fromkeys(named))


def marker_reason(block: Block) -> str | None:
    """The reason a marked block gives (checked), or None for an unmarked one."""
    first = next((line.strip() for line in block.text.splitlines() if line.strip()), "")
    m = MARKER.fullmatch(first)
    if not m:
        assert "not run by the tests" not in block.text, f"{block.where}: the marker must be the block's first line"
        return None
    reason = m["reason"]
    assert reason.startswith(REASONS), f"{block.where}: the reason {reason!r} is none of {REASONS}"
    if reason.startswith(NAMES_A_TEST):
        tests = re.findall(r"tests/test_\w+\.py", reason)
        assert tests and all((ROOT / t).is_file() for t in tests), f"{block.where}: {reason!r} must name the test file that runs a smaller or stopped equivalent"
    if reason.startswith("takes too long for CI"):
        assert DURATION.search(reason), f"{block.where}: {reason!r} must say how long it takes"
    return reason


def block_marks(block: Block) -> tuple:
    """The marks of a block's test: those of the session demos it reads."""
    if block.language not in SHELL_LANGUAGES or MARKER.fullmatch(next((s.strip() for s in block.text.splitlines() if s.strip()), "")):
        return ()
    demos, _, _ = _demo_lines(block.text)
    return tuple(mark for case in demos.values() for mark in SESSION_DEMOS.get(case, ("", ()))[1])


def check_block(block: Block, cwd: Path) -> str:
    """Run ``block`` in the empty folder ``cwd`` or accept its marker; what was done, or an AssertionError saying what failed."""
    if block.language in OTHER_LANGUAGES:
        return f"{block.language}: not a shell block"
    assert block.language in SHELL_LANGUAGES, f"{block.where}: a block in {block.language!r}, which this test does not know: run it, or add the language"
    reason = marker_reason(block)
    if reason is not None:
        return f"marked: {reason}"
    demos, script, embedded = _demo_lines(block.text)
    assert not embedded, f"{block.where}: `cubecal demo` must be a line of its own, to be served from the session's demo: {embedded}"
    for out, case in demos.items():
        assert case in SESSION_DEMOS, (f"{block.where}: the block runs `cubecal demo {' '.join(case)}`, which no other test makes "
                                       f"(those made: {sorted(SESSION_DEMOS)}); use one of those or mark the block")
    prefix = Path(sys.prefix)
    assert (prefix / "bin" / "cubecal").is_file(), f"the tests' environment {prefix} has no bin/cubecal (pip install -e .)"
    (cwd / ".venv").symlink_to(prefix)
    (cwd / "assets").symlink_to(ROOT / "assets")
    for out, case in demos.items():
        run = demo_run(*case)
        assert run.code == 0, run.err
        shutil.copytree(run.folder, cwd / out)
    named = _paths(block.text)
    before = {p for p in named if (cwd / p).exists()}
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(["bash", "-c", "set -eo pipefail\n" + script], cwd=cwd, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, env=os.environ.copy())
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = cpu_after.ru_utime + cpu_after.ru_stime - cpu_before.ru_utime - cpu_before.ru_stime
    assert done.returncode == 0, (f"{block.where}: the block exited {done.returncode}:\n{block.text}--- stdout\n{done.stdout[-2000:]}\n"
                                  f"--- stderr\n{done.stderr[-2000:]}")
    missing = [p for p in named if not (cwd / p).exists()]
    assert not missing, f"{block.where}: the block ran, but names {missing}, which do not exist after it"
    return f"ran in {cpu_s:.1f} s of CPU (its session demos aside); wrote {[p for p in named if p not in before]}"


def _page_blocks() -> list[Block]:
    return [b for page in PAGES for b in page_blocks(page.read_text(), page)]


BLOCKS = _page_blocks()


@pytest.mark.parametrize("block", [pytest.param(b, id=b.where.split(" ")[-1].strip("()") if "included" in b.where else b.where, marks=block_marks(b))
                                   for b in BLOCKS if b.language not in OTHER_LANGUAGES])
def test_the_docs_block_runs_or_says_why_not(block: Block, tmp_path: Path) -> None:
    cwd = tmp_path / "reader"
    cwd.mkdir()
    print(block.where, "->", check_block(block, cwd))


def test_the_blocks_are_found_with_the_readmes_included() -> None:
    shell = [b for b in BLOCKS if b.language in SHELL_LANGUAGES]
    where = " ".join(b.where for b in shell)
    assert "docs/tutorial.md:" in where and "README.md:" in where and "included by docs/howto/real-cell.md" in where, where
    assert any("camera-pose" in b.text for b in shell), "the README's forearm block, included by docs/howto/forearm.md"
    assert len(shell) >= 6, where
    assert any(b.language == "python" for b in BLOCKS)  # found, and left to tests/test_readme_python.py


# ----------------------------------------------------------------- the checker fails where it must


def _one(text: str, tmp_path: Path) -> Block:
    page = tmp_path / "page.md"
    page.write_text(text)
    (block,) = page_blocks(text, page)
    return block


def test_an_unmarked_server_block_fails(tmp_path: Path) -> None:
    block = _one("Teach:\n\n```bash\n.venv/bin/cubecal demo --serve\n```\n", tmp_path)
    with pytest.raises(AssertionError, match=r"page.md:3: the block runs `cubecal demo --camera zivid-one-plus-m --serve`, which no other test makes"):
        check_block(block, tmp_path)
    with pytest.raises(AssertionError, match=r"must be a line of its own"):
        check_block(_one("```\nmkdir -p d && .venv/bin/cubecal demo --out d/x\n```\n", tmp_path), tmp_path)
    marked = _one("```bash\n# not run by the tests: runs until stopped (a server; tests/test_teaching.py stops one)\n.venv/bin/cubecal demo --serve\n```\n", tmp_path)
    assert check_block(marked, tmp_path).startswith("marked: runs until stopped")


def test_a_block_that_exits_2_fails(tmp_path: Path) -> None:
    block = _one("```\nmkdir -p out\n.venv/bin/cubecal calibrate --points nowhere/points.txt --cloud nowhere/cloud.ply --out out/m.txt\n```\n", tmp_path)
    with pytest.raises(AssertionError, match=r"page.md:1: the block exited 2:(.|\n)*--- stderr\n.*nowhere/points.txt"):
        check_block(block, tmp_path)


def test_a_block_that_does_not_write_what_it_names_fails(tmp_path: Path) -> None:
    block = _one("```console\n$ mkdir -p out && touch out/a.txt\nout/b.txt\n$ ls out/a.txt  # out/b.txt is not a command's word\n```\n", tmp_path)
    assert block.text == "mkdir -p out && touch out/a.txt\nls out/a.txt  # out/b.txt is not a command's word\n"
    assert re.fullmatch(r"ran in [0-9.]+ s of CPU \(its session demos aside\); wrote \['out/a.txt'\]", check_block(block, tmp_path))
    again = tmp_path / "again"
    again.mkdir()
    with pytest.raises(AssertionError, match=r"names \['out/b.txt'\], which do not exist after it"):
        check_block(_one("```sh\nmkdir -p out && echo out/b.txt\n```\n", tmp_path), again)


@pytest.mark.parametrize(("first_line", "error"), [
    ("# not run by the tests: too slow", "is none of"),
    ("# not run by the tests: takes too long for CI; tests/test_sweep.py runs small sweeps", "must say how long"),
    ("# not run by the tests: takes too long for CI (20 min)", "must name the test file"),
    ("# not run by the tests: runs until stopped (tests/test_nowhere.py)", "must name the test file"),
], ids=["unknown reason", "no duration", "no test", "a test that does not exist"])
def test_a_marker_without_a_good_reason_fails(tmp_path: Path, first_line: str, error: str) -> None:
    with pytest.raises(AssertionError, match=error):
        check_block(_one(f"```bash\n{first_line}\n.venv/bin/cubecal sweep --trials 120\n```\n", tmp_path), tmp_path)
    with pytest.raises(AssertionError, match="must be the block's first line"):
        check_block(_one(f"```bash\n.venv/bin/cubecal sweep --trials 120\n{first_line}\n```\n", tmp_path), tmp_path)


def test_an_unknown_language_and_an_included_block_are_handled(tmp_path: Path) -> None:
    with pytest.raises(AssertionError, match="a block in 'fish'"):
        check_block(_one("```fish\necho hi\n```\n", tmp_path), tmp_path)
    (tmp_path / "part.md").write_text("intro\n<!-- a -->\n```\necho from the part\n```\n<!-- end a -->\n```\nnot this\n```\n")
    (block,) = page_blocks("```{include} part.md\n:start-after: <!-- a -->\n:end-before: <!-- end a -->\n```\n", tmp_path / "page.md")
    assert block.text == "echo from the part\n" and block.where == f"{tmp_path}/part.md:3 (included by {tmp_path}/page.md:1)"
