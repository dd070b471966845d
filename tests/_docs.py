"""The docs site's pages (``docs/``), for the tests that check what the README used to hold: its tables against the
golden numbers and the committed studies, its command lines against the parsers, its Python blocks by running them."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

_RESULTS_TABLE = re.compile(r"^```\{results-table\} (.+?)\n(.*?)^```[ \t]*$", re.M | re.S)


def page(*names: str) -> str:
    """The Markdown text of the named pages (``"results/captures"``, ...), one after the other."""
    return "\n".join((DOCS / f"{name}.md").read_text() for name in names)


def rendered(*names: str) -> str:
    """The named pages as :func:`page` gives them, with each ``results-table`` directive replaced by the Markdown table
    it renders (``docs/_ext/results_table.py``, from the files it names, relative to its page, as the site build reads them)."""
    sys.path.insert(0, str(DOCS / "_ext"))
    import results_table

    def render(m: re.Match, folder: Path) -> str:
        lines = m[2].splitlines()
        options = dict(re.fullmatch(r":([\w-]+):\s*(.*)", line).groups() for line in lines if line.startswith(":"))
        body = [line for line in lines if not line.startswith(":")]
        return results_table.render_files(body, [(folder / a).resolve() for a in m[1].split()], options) + "\n"

    return "\n".join(_RESULTS_TABLE.sub(lambda m: render(m, (DOCS / name).parent), page(name)) for name in names)


def pages() -> list[Path]:
    """Every Markdown page of the site, in a fixed order."""
    return sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)
