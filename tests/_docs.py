"""The docs site's pages (``docs/``), for the tests that check what the README used to hold: its tables against the
golden numbers and the committed studies, its command lines against the parsers, its Python blocks by running them."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def page(*names: str) -> str:
    """The Markdown text of the named pages (``"results/captures"``, ...), one after the other."""
    return "\n".join((DOCS / f"{name}.md").read_text() for name in names)


def pages() -> list[Path]:
    """Every Markdown page of the site, in a fixed order."""
    return sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)
