"""Checks of a folder's ``cubecal-manifest.json`` against the files themselves, hashed here with hashlib."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

MANIFEST = "cubecal-manifest.json"


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def hashes(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder``, by its path relative to it."""
    return {p.relative_to(folder).as_posix(): sha256_of(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_manifest_lists_every_file(folder: Path, *, command: str) -> dict:
    """Every file under ``folder`` (but the manifest) is listed by ``folder``'s manifest with its own sha256 and size,
    written by ``command``, and the manifest lists nothing else; returns the entries."""
    doc = json.loads((folder / MANIFEST).read_text())
    assert doc["format"] == "cubecal-manifest"
    entries = doc["files"]
    on_disk = {k: v for k, v in hashes(folder).items() if k != MANIFEST}
    assert set(entries) == set(on_disk), (sorted(entries), sorted(on_disk))
    for name, entry in entries.items():
        assert entry["sha256"] == on_disk[name], name
        assert entry["size"] == (folder / name).stat().st_size, name
        assert entry["command"] == command, (name, entry["command"])
        assert "previous_sha256" not in entry, name  # the rename finished: only the new content is listed
    return entries
