"""The docs site's command-line reference is generated from the parsers: every option of every command is in it.

The page ``docs/reference/cli.md`` (sphinx-argparse on ``sim.cli.commands.build_parser``) is built here on its own, in a
few seconds, and each command's section of the HTML must list every option string and positional argument of that
command's parser. Needs the extra ``docs`` (Sphinx, sphinx-argparse, myst-parser); without it the test is skipped,
unless ``CUBECAL_REQUIRE_DOCS=1`` (``.ci/docs`` sets it), where it fails.
"""

from __future__ import annotations

import argparse
import html
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sim.cli.commands import build_parser

from _cli import commands as command_tree

ROOT = Path(__file__).resolve().parents[1]
DOCS_MODULES = ("sphinx", "sphinxarg", "myst_parser")


def _require_docs_tools() -> None:
    import importlib.util

    missing = [m for m in DOCS_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        if os.environ.get("CUBECAL_REQUIRE_DOCS") == "1":
            pytest.fail(f"CUBECAL_REQUIRE_DOCS=1 but {', '.join(missing)} not installed: pip install -c requirements.lock -e '.[docs]'")
        pytest.skip(f"the docs extra is not installed ({', '.join(missing)})")


def _expected(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string and positional argument of one command (its own, not its subcommands'), --help aside, and
    as are the options ``--help`` hides (``help=argparse.SUPPRESS``: the deprecated alias ``transform --units``)."""
    names = set()
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)) or action.help == argparse.SUPPRESS:
            continue
        names |= set(action.option_strings) if action.option_strings else {action.metavar or action.dest}
    return names


@pytest.fixture(scope="module")
def cli_html(tmp_path_factory) -> str:
    _require_docs_tools()
    src = tmp_path_factory.mktemp("cli-src")
    (src / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(ROOT)!r})\nextensions = ['myst_parser', 'sphinxarg.ext']\n"
                                 "source_suffix = {'.md': 'markdown'}\n")
    (src / "index.md").write_text((ROOT / "docs" / "reference" / "cli.md").read_text())
    out = tmp_path_factory.mktemp("cli-html")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-q", "-b", "html", str(src), str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    return (out / "index.html").read_text()


def test_every_option_of_every_command_is_in_the_cli_reference(cli_html: str) -> None:
    commands = list(command_tree(build_parser()))
    assert len(commands) > 20  # cubecal, its commands, the studies
    assert sum(len(_expected(p)) for _, p in commands) > 250  # 259 when this test was written
    starts = {}
    for path, _ in commands[1:]:  # cubecal's own arguments come first on the page, in no section of their own
        m = re.search(rf'<section id="{re.escape("-".join(path))}">', cli_html)
        assert m, f"no section for `{' '.join(path)}` in the CLI reference"
        starts[path] = m.start()
    starts[commands[0][0]] = 0
    ordered = sorted(starts.values()) + [len(cli_html)]
    missing = []
    for path, parser in commands:
        start = starts[path]
        region = cli_html[start:ordered[ordered.index(start) + 1]]  # up to the next command's section
        shown = {name.strip() for kbd in re.findall(r"<kbd>([^<]*)</kbd>", region) for name in html.unescape(kbd).split(",")}
        missing += [f"`{' '.join(path)}` {name}" for name in sorted(_expected(parser) - shown)]
    assert not missing, "not in the generated CLI reference: " + "; ".join(missing)


def test_the_check_finds_a_missing_option(cli_html: str) -> None:
    """The check above can fail: an option removed from the built page is reported."""
    assert "<kbd>--table-candidates</kbd>" in cli_html
    gutted = cli_html.replace("<kbd>--table-candidates</kbd>", "<kbd>--gone</kbd>")
    with pytest.raises(AssertionError, match="table-candidates"):
        test_every_option_of_every_command_is_in_the_cli_reference(gutted)
