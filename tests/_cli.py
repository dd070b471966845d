"""The command line's parser tree, walked the same way by every test that checks each command."""

from __future__ import annotations

import argparse


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("cubecal",)):
    """(path, parser) for the parser and every subcommand below it, depth first, in the order the parser lists them
    (the order the generated reference shows them)."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from commands(sub, path + (name,))
