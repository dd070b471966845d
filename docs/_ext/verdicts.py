"""The verdict's numbers, rendered from the code at build time: the ``verdict-thresholds`` directive and two roles.

- ``verdict-thresholds``: the table of the verdicts, their exit codes and their residual limits, the limits from
  ``calib.VerdictThresholds()`` (its defaults, in mm) and, beside each, the option of ``cubecal calibrate`` (and
  ``verify``) that changes it, found in the parser by its destination (``ok_rms_m`` -> ``--ok-rms-mm``). A limit with no
  such option is an error, so a renamed option fails the build.
- role ``option-default``, as in ``{option-default}`calibrate --max-excluded` ``: the default of that option of that
  command, from the parser (``sim.cli.commands.build_parser``), formatted with ``:g``;
- role ``code-value``, as in ``{code-value}`calib.solve.SAME_FRAME_TRANSLATION_M mm` ``: a module's number, or a
  class's (a dataclass field's default: ``calib.SolveOptions.outlier_k``), formatted with ``:g``; an optional second
  word converts it: ``mm`` (metres to mm), ``deg`` (radians to degrees), ``1/x`` (its reciprocal).

A name the code does not have is a warning (an error under ``sphinx-build -W``), so a renamed option or constant fails
the build instead of showing a stale number.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import math
from dataclasses import fields
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective, SphinxRole

from commands_overview import DEFAULT_PARSER, load_parser, walk

#: The verdicts, worst last: (name, the name of its exit code in calib/cli/_main.py).
VERDICTS = (("ok", "EXIT_OK"), ("poor", "EXIT_POOR"), ("fail", "EXIT_FAIL"))
logger = logging.getLogger(__name__)
CONVERSIONS = {"": lambda v: v, "mm": lambda v: v * 1e3, "deg": math.degrees, "1/x": lambda v: 1.0 / v}


class ValueLookupError(ValueError):
    """A role or the directive names something the code does not have (the message says what)."""


def _option_for(parser: argparse.ArgumentParser, dest: str) -> argparse.Action:
    for action in parser._actions:
        if action.dest == dest and action.option_strings:
            return action
    raise ValueLookupError(f"`{parser.prog}` has no option for {dest!r}")


def thresholds_markdown(thresholds: Any, parser: argparse.ArgumentParser) -> str:
    """The verdicts' table as Markdown: per verdict, its exit code and its RMS and largest-residual limits (mm, from
    ``thresholds``, a ``calib.VerdictThresholds``), each with the option of ``parser`` (calibrate's) that sets it."""
    from calib.cli import _main

    limits = {f.name: getattr(thresholds, f.name) for f in fields(thresholds)}
    expected = {"ok_rms_m", "ok_max_m", "poor_rms_m", "poor_max_m"}
    if set(limits) != expected:
        raise ValueLookupError(f"VerdictThresholds has fields {sorted(limits)}; this table shows {sorted(expected)}")
    option = {name: _option_for(parser, name[:-2] + "_mm").option_strings[0] for name in limits}
    rows = ["| verdict | exit code | residual RMS | largest residual |", "|---|---|---|---|"]
    for name, exit_name in VERDICTS:
        code = getattr(_main, exit_name)
        if name == "fail":
            rows.append(f"| `fail` | {code} | above {limits['poor_rms_m'] * 1e3:g} mm | or above {limits['poor_max_m'] * 1e3:g} mm |")
        else:
            rms, mx = f"{name}_rms_m", f"{name}_max_m"
            rows.append(f"| `{name}` | {code} | at most {limits[rms] * 1e3:g} mm (`{option[rms]}`) "
                        f"| and at most {limits[mx] * 1e3:g} mm (`{option[mx]}`) |")
    return "\n".join(rows)


def option_default(text: str, root: argparse.ArgumentParser) -> str:
    """The default of ``"COMMAND ... --option"`` (``"calibrate --max-excluded"``) in the parser tree ``root``."""
    *words, flag = text.split()
    commands = {c.path[1:]: c.parser for c in walk(root)}
    if tuple(words) not in commands:
        raise ValueLookupError(f"no command `{' '.join([root.prog, *words])}`")
    for action in commands[tuple(words)]._actions:
        if flag in action.option_strings:
            if action.default is None or action.default == argparse.SUPPRESS:
                raise ValueLookupError(f"`{' '.join([root.prog, *words])} {flag}` has no default")
            return format(action.default, "g") if isinstance(action.default, (int, float)) else str(action.default)
    raise ValueLookupError(f"`{' '.join([root.prog, *words])}` has no option {flag}")


def code_value(text: str) -> str:
    """``"module.NAME [mm|deg|1/x]"``: the constant, converted, formatted with ``:g``."""
    name, _, conversion = text.strip().partition(" ")
    if conversion not in CONVERSIONS:
        raise ValueLookupError(f"{text!r}: unknown conversion {conversion!r}; expected one of {', '.join(c for c in CONVERSIONS if c)}")
    parts = name.split(".")
    for n in range(len(parts) - 1, 0, -1):  # the longest importable module, then attributes (a dataclass field's default)
        try:
            value: Any = importlib.import_module(".".join(parts[:n]))
        except ImportError:
            continue
        try:
            for attr in parts[n:]:
                value = getattr(value, attr)
        except AttributeError:
            break
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return format(CONVERSIONS[conversion](value), "g")
        break
    raise ValueLookupError(f"no numeric constant {name!r}")


class VerdictThresholdsTable(SphinxDirective):
    """``verdict-thresholds``: the verdicts' table from ``calib.VerdictThresholds()`` and the parser."""

    def run(self) -> list[nodes.Node]:
        from calib import VerdictThresholds

        calibrate = {c.path: c.parser for c in walk(_parser())}[("cubecal", "calibrate")]
        try:
            text = thresholds_markdown(VerdictThresholds(), calibrate)
        except ValueLookupError as e:
            raise self.error(f"verdict-thresholds: {e}") from None
        container = nodes.container(classes=["verdict-thresholds"])
        self.state.nested_parse(StringList(text.splitlines(), source=self.env.docname), self.content_offset, container)
        return [container]


class _ValueRole(SphinxRole):
    def lookup(self, text: str) -> str:
        raise NotImplementedError

    def run(self) -> tuple[list[nodes.Node], list[nodes.system_message]]:
        try:
            return [nodes.Text(self.lookup(self.text))], []
        except ValueLookupError as e:
            logger.warning(f"{self.name}: {e}", location=self.get_location())
            return [nodes.literal(self.rawtext, self.text)], []


@functools.lru_cache(maxsize=1)
def _parser() -> argparse.ArgumentParser:
    return load_parser(DEFAULT_PARSER)


class OptionDefaultRole(_ValueRole):
    def lookup(self, text: str) -> str:
        return option_default(text, _parser())


class CodeValueRole(_ValueRole):
    def lookup(self, text: str) -> str:
        return code_value(text)


def setup(app: Sphinx) -> dict:
    app.add_directive("verdict-thresholds", VerdictThresholdsTable)
    app.add_role("option-default", OptionDefaultRole())
    app.add_role("code-value", CodeValueRole())
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


__all__ = ["VerdictThresholdsTable", "ValueLookupError", "code_value", "option_default", "thresholds_markdown", "setup"]
