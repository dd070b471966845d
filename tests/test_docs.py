"""The docs site's command-line reference is generated from the parsers: every option of every command is in it.

The page ``docs/reference/cli.md`` (sphinx-argparse on ``sim.cli.commands.build_parser``) is built here with
``docs/reference/commands.md`` (the ``commands-overview`` directive, ``docs/_ext/commands_overview.py``), in a few
seconds. Each command's section of the reference must list every option string and positional argument of that
command's parser, and the overview must list every command, linked to its section, with its usage line. The page
``docs/reference/exit-codes.md`` is built beside them: its verdict limits and defaults must be the code's
(``docs/_ext/verdicts.py``). Needs the extra ``docs`` (Sphinx, sphinx-argparse, myst-parser); without it the test is skipped,
unless ``CUBECAL_REQUIRE_DOCS=1`` (``.ci/docs`` sets it), where it fails.
"""

from __future__ import annotations

import argparse
import html
import importlib
import math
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
def site(tmp_path_factory) -> dict[str, str]:
    """The command-line reference (``index``, from docs/reference/cli.md), the commands overview (``commands``, from
    docs/reference/commands.md) and the exit codes (``exit-codes``), built together as a tiny site: the HTML of each. The overview's links to other
    pages of the real site do not resolve here (warnings, not errors: no -W)."""
    _require_docs_tools()
    src = tmp_path_factory.mktemp("cli-src")
    (src / "conf.py").write_text(f"import sys\nsys.path.insert(0, {str(ROOT)!r})\nsys.path.insert(0, {str(ROOT / 'docs' / '_ext')!r})\n"
                                 "extensions = ['myst_parser', 'sphinxarg.ext', 'commands_overview', 'verdicts']\n"
                                 "source_suffix = {'.md': 'markdown'}\n")
    (src / "index.md").write_text((ROOT / "docs" / "reference" / "cli.md").read_text())
    (src / "commands.md").write_text((ROOT / "docs" / "reference" / "commands.md").read_text())
    (src / "exit-codes.md").write_text((ROOT / "docs" / "reference" / "exit-codes.md").read_text())
    out = tmp_path_factory.mktemp("cli-html")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-q", "-b", "html", str(src), str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "no command xref target" not in run.stderr, run.stderr[-3000:]
    assert "option-default:" not in run.stderr and "code-value:" not in run.stderr, run.stderr[-3000:]
    return {name: (out / f"{name}.html").read_text() for name in ("index", "commands", "exit-codes")}


@pytest.fixture(scope="module")
def cli_html(site: dict[str, str]) -> str:
    return site["index"]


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


# ------------------------------------------------------------------------------------- the commands overview


def _text(fragment: str) -> str:
    return " ".join(html.unescape(re.sub(r"<[^>]+>", "", fragment)).split())


def _overview_missing(overview_html: str, cli_html: str) -> list[str]:
    """What the built overview lacks: per command of the parser (walked by tests/_cli.py, not by the extension), an
    entry named as the command, linked to an id of the CLI reference, followed by a usage line that starts with the
    command and names each of its options (the first option string of each, as argparse's usage shows them)."""
    entries = [(m.start(), m[1], _text(m[2])) for m in
               re.finditer(r'<a class="reference internal" href="index\.html#([^"]+)"[^>]*>(<code.*?</code>)</a>', overview_html, re.S)]
    ids = set(re.findall(r'id="([^"]+)"', cli_html))
    missing = []
    for path, parser in command_tree(build_parser()):
        name = " ".join(path)
        found = [(start, anchor) for start, anchor, text in entries if text == name]
        if not found:
            missing.append(f"`{name}`: no entry")
            continue
        start, anchor = found[0]
        if anchor not in ids:
            missing.append(f"`{name}`: links to #{anchor}, which the CLI reference does not have")
        block = re.search(r"<pre>(.*?)</pre>", overview_html[start:], re.S)
        shown = _text(block[1]) if block else ""
        if not shown.startswith(f"usage: {name}"):
            missing.append(f"`{name}`: no usage line after its name")
            continue
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction) or action.help == argparse.SUPPRESS:
                continue
            word = action.option_strings[0] if action.option_strings else (action.metavar or action.dest)
            if not re.search(rf"(?<![\w-]){re.escape(word)}(?![\w-])", shown):
                missing.append(f"`{name}`: {word} not in its usage line")
    return missing


def test_the_overview_lists_every_command_with_its_usage_and_a_link(site: dict[str, str]) -> None:
    assert len(list(command_tree(build_parser()))) > 20
    missing = _overview_missing(site["commands"], site["index"])
    assert not missing, "the commands overview lacks: " + "; ".join(missing)


def test_the_overview_check_finds_a_missing_command(site: dict[str, str]) -> None:
    """The check above can fail: an entry removed from the built page, or a link to no section, is reported."""
    page = site["commands"]
    entry = re.search(r'<p><a class="reference internal" href="index\.html#cubecal-study-all".*?</pre>', page, re.S)
    assert entry
    with pytest.raises(AssertionError, match="`cubecal study all`: no entry"):
        test_the_overview_lists_every_command_with_its_usage_and_a_link({**site, "commands": page.replace(entry[0], "")})
    relinked = page.replace('href="index.html#cubecal-sweep"', 'href="index.html#cubecal-sweeps"')
    with pytest.raises(AssertionError, match="`cubecal sweep`: links to #cubecal-sweeps"):
        test_the_overview_lists_every_command_with_its_usage_and_a_link({**site, "commands": relinked})


def test_the_extension_walks_the_parser_as_the_tests_do() -> None:
    """docs/_ext cannot import tests/: its own walk must give the same commands, in the same order, as tests/_cli.py's,
    and a command added to the parser shows up in the overview's Markdown with its help and usage line."""
    _require_docs_tools()
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import commands_overview

    parser = build_parser()
    assert [c.path for c in commands_overview.walk(parser)] == [path for path, _ in command_tree(parser)]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    study = next(a for a in sub.choices["study"]._actions if isinstance(a, argparse._SubParsersAction))
    study.add_parser("extra-study", help="a study no page knows").add_argument("--wobble-mm", type=float)
    text = commands_overview.overview_markdown(parser)
    assert "{commands:command}`cubecal study extra-study`: a study no page knows" in text
    assert re.search(r"usage: cubecal study extra-study \[-h\] \[--wobble-mm WOBBLE_MM\]", text)
    assert [c.path for c in commands_overview.walk(parser)] == [path for path, _ in command_tree(parser)]


def test_a_note_for_a_command_the_parser_lacks_is_an_error() -> None:
    _require_docs_tools()
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    import commands_overview

    known = {c.name for c in commands_overview.walk(build_parser())}
    notes = commands_overview.parse_notes(["cubecal demo: the twin;", "  more of it.", "cubecal study all: all."], known)
    assert notes == {"cubecal demo": "the twin;\n  more of it.", "cubecal study all": "all."}
    with pytest.raises(commands_overview.OverviewError, match="`cubecal demos`, which the parser does not have"):
        commands_overview.parse_notes(["cubecal demos: the twin."], known)
    with pytest.raises(commands_overview.OverviewError, match="commands the parser does not have: cubecal gone"):
        commands_overview.overview_markdown(build_parser(), {"cubecal gone": "a note"})


# ------------------------------------------------------------------------------------- the verdicts' numbers


def _ext(name: str):
    _require_docs_tools()
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    return importlib.import_module(name)


def _table_rows(fragment: str) -> list[list[str]]:
    return [[_text(c) for c in re.findall(r"<t[hd].*?</t[hd]>", row, re.S)] for row in re.findall(r"<tr.*?</tr>", fragment, re.S)]


def test_the_verdict_table_shows_the_code_s_limits_and_changes_with_them() -> None:
    """The table's limits are calib.VerdictThresholds()'s, in mm, each beside the option whose default is that limit
    (read from the parser: an independent route to the same numbers); other thresholds render other numbers."""
    from calib import VerdictThresholds

    verdicts = _ext("verdicts")
    calibrate = dict(command_tree(build_parser()))[("cubecal", "calibrate")]
    defaults = {a.option_strings[0]: a.default for a in calibrate._actions if a.option_strings}
    rows = verdicts.thresholds_markdown(VerdictThresholds(), calibrate).splitlines()
    assert rows[2] == (f"| `ok` | 0 | at most {defaults['--ok-rms-mm']:g} mm (`--ok-rms-mm`) | and at most {defaults['--ok-max-mm']:g} mm (`--ok-max-mm`) |")
    assert rows[3] == (f"| `poor` | 1 | at most {defaults['--poor-rms-mm']:g} mm (`--poor-rms-mm`) "
                       f"| and at most {defaults['--poor-max-mm']:g} mm (`--poor-max-mm`) |")
    assert rows[4] == f"| `fail` | 2 | above {defaults['--poor-rms-mm']:g} mm | or above {defaults['--poor-max-mm']:g} mm |"
    other = verdicts.thresholds_markdown(VerdictThresholds(ok_rms_m=0.7e-3, ok_max_m=1.5e-3, poor_rms_m=2.5e-3, poor_max_m=6e-3), calibrate)
    assert other.splitlines()[2:] == ["| `ok` | 0 | at most 0.7 mm (`--ok-rms-mm`) | and at most 1.5 mm (`--ok-max-mm`) |",
                                      "| `poor` | 1 | at most 2.5 mm (`--poor-rms-mm`) | and at most 6 mm (`--poor-max-mm`) |",
                                      "| `fail` | 2 | above 2.5 mm | or above 6 mm |"]
    renamed = argparse.ArgumentParser(prog="cubecal calibrate")
    renamed.add_argument("--ok-rms", dest="ok_rms", type=float)
    with pytest.raises(verdicts.ValueLookupError, match=r"has no option for 'ok_rms_mm'"):
        verdicts.thresholds_markdown(VerdictThresholds(), renamed)


def test_the_exit_codes_page_renders_the_defaults_of_the_code(site: dict[str, str]) -> None:
    """The built page: the verdicts' table holds the limits of calib.VerdictThresholds() (mm), and the defaults it
    quotes are the parser's and the calibrator's constants, as the code has them now."""
    from calib import SolveOptions, VerdictThresholds
    from calib.solve import SAME_FRAME_ROTATION_RAD, SAME_FRAME_TRANSLATION_M

    page = site["exit-codes"]
    v = VerdictThresholds()
    table = next(t for t in re.findall(r"<table.*?</table>", page, re.S) if "residual RMS" in t)
    assert _table_rows(table)[1:] == [["ok", "0", f"at most {v.ok_rms_m * 1e3:g} mm (--ok-rms-mm)", f"and at most {v.ok_max_m * 1e3:g} mm (--ok-max-mm)"],
                                      ["poor", "1", f"at most {v.poor_rms_m * 1e3:g} mm (--poor-rms-mm)", f"and at most {v.poor_max_m * 1e3:g} mm (--poor-max-mm)"],
                                      ["fail", "2", f"above {v.poor_rms_m * 1e3:g} mm", f"or above {v.poor_max_m * 1e3:g} mm"]]
    calibrate = dict(command_tree(build_parser()))[("cubecal", "calibrate")]
    default = {a.option_strings[0]: a.default for a in calibrate._actions if a.option_strings}
    text = _text(page)
    for quoted in (f"--max-excluded ({default['--max-excluded']})", f"--min-vertices ({default['--min-vertices']})",
                   f"--outlier-mm ({default['--outlier-mm']:g} mm) and {SolveOptions().outlier_k:g} σ",
                   f"Beyond {default['--mount-tolerance-mm']:g} mm (--mount-tolerance-mm) or {default['--mount-tolerance-deg']:g}° (--mount-tolerance-deg)",
                   f"within {SAME_FRAME_TRANSLATION_M * 1e3:g} mm and {math.degrees(SAME_FRAME_ROTATION_RAD):g}° of the identity"):
        assert quoted in text, quoted


def test_a_value_the_code_lacks_is_an_error() -> None:
    verdicts = _ext("verdicts")
    parser = build_parser()
    assert verdicts.option_default("calibrate --max-excluded", parser) == str(dict(command_tree(parser))[("cubecal", "calibrate")].get_default("max_excluded"))
    assert verdicts.code_value("calib.SolveOptions.outlier_k") == f"{__import__('calib').SolveOptions().outlier_k:g}"
    with pytest.raises(verdicts.ValueLookupError, match=r"`cubecal calibrate` has no option --max-excludes"):
        verdicts.option_default("calibrate --max-excludes", parser)
    with pytest.raises(verdicts.ValueLookupError, match=r"no command `cubecal calibrates`"):
        verdicts.option_default("calibrates --max-excluded", parser)
    with pytest.raises(verdicts.ValueLookupError, match=r"no numeric constant 'calib.solve.SAME_FRAME_TRANSLATION_MM'"):
        verdicts.code_value("calib.solve.SAME_FRAME_TRANSLATION_MM mm")
