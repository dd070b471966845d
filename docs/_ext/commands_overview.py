"""The ``commands-overview`` directive: every command of the command line, generated from the parser.

For the command, each of its subcommands and theirs (``cubecal study all``), in the order the parser lists them, the
directive shows the command's name linked to its section of the generated reference (sphinx-argparse's
``{commands:command}`` role, so a command without a section there is a warning, an error under ``sphinx-build -W``),
its one-line help (the ``help=`` of ``add_parser``; the description for the top command, which has none), and its
usage line as argparse formats it. Nothing of it is typed on the page, so a new option or command shows up at the next
build. The directive's body adds the page's own notes, one per command, in Markdown::

    ```{commands-overview}
    cubecal demo: the whole twin; see {doc}`/tutorial`.
    cubecal study all: ...
    ```

A note starts with the command's full name and a colon at the start of a line; the lines up to the next note continue
it. A note for a command the parser does not have is an error, so a renamed command fails the build instead of
leaving a stale note. Option ``:parser: MODULE:FUNCTION`` names the function that builds the parser (default
``sim.cli.commands:build_parser``).
"""

from __future__ import annotations

import argparse
import importlib
import re
from collections.abc import Iterator
from dataclasses import dataclass

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

DEFAULT_PARSER = "sim.cli.commands:build_parser"
#: Characters per line of the usage lines: fixed, so that the page does not depend on the building terminal's width.
USAGE_WIDTH = 88


@dataclass(frozen=True)
class Command:
    """One command of a parser tree: its words (``("cubecal", "study", "all")``), its parser, and its one-line help."""

    path: tuple[str, ...]
    parser: argparse.ArgumentParser
    help: str

    @property
    def name(self) -> str:
        return " ".join(self.path)


def walk(parser: argparse.ArgumentParser, path: tuple[str, ...] | None = None, help: str | None = None) -> Iterator[Command]:
    """The parser and every subcommand below it, depth first, in the order the parser lists them (as the generated
    reference shows them). A subcommand's help is its ``add_parser(help=...)``, else its description."""
    path = path or (parser.prog,)
    yield Command(path, parser, help or parser.description or "")
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield from walk(sub, path + (name,), helps.get(name))


def usage(parser: argparse.ArgumentParser, width: int = USAGE_WIDTH) -> str:
    """The usage line ``parser.format_usage()`` prints, wrapped at ``width`` characters whatever the terminal."""
    formatter = parser.formatter_class(prog=parser.prog, width=width)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


class OverviewError(ValueError):
    """The overview's notes do not fit the parser (the message says how)."""


def parse_notes(lines: list[str], known: set[str]) -> dict[str, str]:
    """The directive's body as {command name: note}; a note for a command not in ``known`` is an error."""
    start = re.compile(r"^(%s):\s*(.*)$" % "|".join(sorted(map(re.escape, known), key=len, reverse=True)))
    notes: dict[str, list[str]] = {}
    current = None
    for line in lines:
        m = start.match(line)
        if m:
            current = m[1]
            if current in notes:
                raise OverviewError(f"two notes for `{current}`")
            notes[current] = [m[2]]
        elif re.match(r"^cubecal( [a-z0-9-]+)*:", line):
            raise OverviewError(f"a note for `{line.split(':')[0]}`, which the parser does not have")
        elif current is None:
            if line.strip():
                raise OverviewError(f"text before the first note: {line.strip()[:60]!r}")
        else:
            notes[current].append(line)
    return {k: "\n".join(v).strip() for k, v in notes.items()}


def overview_markdown(parser: argparse.ArgumentParser, notes: dict[str, str] | None = None) -> str:
    """The overview as MyST Markdown: per command, its linked name and help, its usage line, and its note."""
    notes = dict(notes or {})
    commands = list(walk(parser))
    unknown = set(notes) - {c.name for c in commands}
    if unknown:
        raise OverviewError(f"notes for commands the parser does not have: {', '.join(sorted(unknown))}")
    out = []
    for c in commands:
        lead = c.help.strip()
        out += [f"{{commands:command}}`{c.name}`" + (f": {lead}" if lead else ""), "",
                "```text", usage(c.parser), "```", ""]
        if notes.get(c.name):
            out += [notes[c.name], ""]
    return "\n".join(out)


def load_parser(spec: str) -> argparse.ArgumentParser:
    module, _, function = spec.partition(":")
    return getattr(importlib.import_module(module), function)()


class CommandsOverview(SphinxDirective):
    """``commands-overview``: every command, its help and usage line, from the parser (see the module's docstring)."""

    has_content = True
    option_spec = {"parser": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        parser = load_parser(self.options.get("parser", DEFAULT_PARSER))
        try:
            notes = parse_notes(list(self.content), {c.name for c in walk(parser)})
            text = overview_markdown(parser, notes)
        except OverviewError as e:
            raise self.error(f"commands-overview: {e}") from None
        container = nodes.container(classes=["commands-overview"])
        self.state.nested_parse(StringList(text.splitlines(), source=self.env.docname), self.content_offset, container)
        return [container]


def setup(app: Sphinx) -> dict:
    app.setup_extension("sphinxarg.ext")  # the {commands:command} role and the anchors it links to
    app.add_directive("commands-overview", CommandsOverview)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


__all__ = ["Command", "CommandsOverview", "OverviewError", "overview_markdown", "parse_notes", "usage", "walk", "setup"]
