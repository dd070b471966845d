"""What cubecal wrote: a manifest per output folder, and the refusals that keep every other file untouched.

Each folder cubecal writes into gets a ``cubecal-manifest.json``: per file (its path relative to the folder) the
sha256, the size, the command that wrote it and when. A file the manifest lists, with the hash it lists, is
cubecal's; every other file, and a listed file whose content changed since (the user edited it), is the user's.
cubecal never replaces, appends to or deletes a user's file:

- a folder command (``with output_folder(out, command=...)``) refuses, before any work, a folder holding any file
  that is not cubecal's, naming them; ``--force`` does not change that;
- a single output (``check_output_file``) that exists is refused without ``--force``; the message says whether
  cubecal wrote it.

Writes go through :func:`calib.atomic_write`, which records the file here when it lies in an active output folder
(or is a checked single output): the manifest entry is written first, naming both the old and the new content,
then the file is renamed into place, then the old content's hash is dropped. A crash at any point leaves every file
matching its entry. A log that is appended to (:func:`append_output`) is cubecal's while it starts with the bytes
the manifest lists (an interrupted append leaves it longer).
"""

from __future__ import annotations

import contextlib
import contextvars
import datetime
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from ..errors import InputError

__all__ = ["MANIFEST_NAME", "atomic_write", "output_folder", "check_output_folder", "check_output_file", "output_scope", "append_output", "replace_output",
           "recording_into", "manifest_entries", "file_owner"]

#: The manifest's file name, in every folder cubecal writes into.
MANIFEST_NAME = "cubecal-manifest.json"
_FORMAT = "cubecal-manifest"
_VERSION = 1
#: Files named in a refusal, at most (then the count).
_NAMES_SHOWN = 3
#: A folder scan stops counting foreign files here (a home folder given as --out need not be walked to its end).
_FOREIGN_COUNT_LIMIT = 1000


@dataclass
class _Folder:
    """An active output folder of this process: every atomic write under ``root`` is recorded in its manifest."""
    root: Path
    command: str
    present: frozenset = frozenset()  # relative names present when the folder was checked
    log_hashes: dict = field(default_factory=dict)  # relative name -> (size, running sha256) of logs appended to


@dataclass
class _Scope:
    """One command's run: its name for the manifest, and the single outputs it checked (and may record)."""
    command: str
    planned: set = field(default_factory=set)  # resolved paths of checked single outputs


_FOLDERS: contextvars.ContextVar[tuple] = contextvars.ContextVar("cubecal_output_folders", default=())
_SCOPE: contextvars.ContextVar[_Scope | None] = contextvars.ContextVar("cubecal_output_scope", default=None)
_DEFAULT_SCOPE = _Scope("cubecal")


# ----------------------------------------------------------------- the manifest file


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds").replace("+00:00", "Z")


def _sha256(path: Path, size: int | None = None) -> str:
    """sha256 of ``path``'s first ``size`` bytes (all of it when None)."""
    h = hashlib.sha256()
    left = size
    with open(path, "rb") as f:
        while left is None or left > 0:
            chunk = f.read(1 << 20 if left is None else min(1 << 20, left))
            if not chunk:
                break
            h.update(chunk)
            if left is not None:
                left -= len(chunk)
    return h.hexdigest()


def _load(root: Path) -> dict:
    """The manifest of ``root`` (an empty one when there is none).

    Raises
    ------
    InputError
        A file of the manifest's name that is not a cubecal manifest (the user's, then).
    """
    path = root / MANIFEST_NAME
    if not path.is_file():
        return {"format": _FORMAT, "version": _VERSION, "files": {}}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT or not isinstance(doc.get("files"), dict):
        raise InputError(f"{path} is not a cubecal manifest (cubecal did not write it); move it away, or write into another folder")
    return doc


def _save(root: Path, doc: dict) -> None:
    # (atomic_write does not record the manifest itself)
    doc = {"format": _FORMAT, "version": _VERSION,
           "about": "the files cubecal wrote in this folder, with their sha256; cubecal replaces only these, and only while their hash matches",
           "files": dict(sorted(doc["files"].items()))}
    text = json.dumps(doc, indent=1) + "\n"
    atomic_write(root / MANIFEST_NAME, lambda tmp: tmp.write_text(text, encoding="utf-8"))


@contextlib.contextmanager
def _locked(root: Path) -> Iterator[None]:
    """Hold an exclusive lock on folder ``root`` (its manifest's read-modify-write), across processes where the OS allows."""
    try:
        import fcntl
    except ImportError:  # Windows: one process writes a folder
        yield
        return
    fd = os.open(root, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _is_own(path: Path, entry: dict) -> bool:
    """Whether file ``path`` holds what the manifest ``entry`` says cubecal wrote."""
    try:
        size = path.stat().st_size
        if entry.get("log"):
            return size >= int(entry["size"]) and _sha256(path, int(entry["size"])) == entry["sha256"]
        hashes = {int(entry["size"]): {entry["sha256"]}}
        if "previous_sha256" in entry:  # a crash between the manifest and the rename: the old content is still cubecal's
            hashes.setdefault(int(entry["previous_size"]), set()).add(entry["previous_sha256"])
        return size in hashes and _sha256(path) in hashes[size]
    except (OSError, KeyError, TypeError, ValueError):
        return False


def manifest_entries(folder: str | Path) -> dict[str, dict]:
    """The manifest of ``folder``: what cubecal wrote there.

    Parameters
    ----------
    folder : str or Path
        A folder (one without a manifest has an empty one).

    Returns
    -------
    dict
        Relative file name (``/``-separated) -> ``{"sha256", "size" (bytes), "command", "written_utc", ...}``; a log
        appended to has ``"log": True`` (its first ``size`` bytes are what cubecal wrote).

    Raises
    ------
    InputError
        A file of the manifest's name that is not a cubecal manifest.
    """
    return dict(_load(Path(folder))["files"])


def file_owner(path: str | Path) -> str | None:
    """The cubecal command that wrote ``path``, as its folder's manifest lists it with a matching hash.

    Parameters
    ----------
    path : str or Path
        A file.

    Returns
    -------
    str or None
        ``"cubecal calibrate"``, say; None if cubecal did not write it, or it changed since (or the folder's manifest is not cubecal's).
    """
    path = Path(path)
    try:
        entry = _load(path.parent.resolve()).get("files", {}).get(path.name)
    except InputError:
        return None
    return entry.get("command", "cubecal") if entry is not None and _is_own(path, entry) else None


def _listed(path: Path) -> bool:
    try:
        return path.name in _load(path.parent.resolve())["files"]
    except InputError:
        return False


# ----------------------------------------------------------------- folder scans and refusals


@dataclass(frozen=True)
class _Scan:
    own: dict  # relative name -> its manifest entry (cubecal's, hash matching)
    foreign: list  # relative names of files cubecal did not write
    edited: list  # relative names of listed files changed since
    manifests: tuple  # relative folders with a manifest of their own (nested)
    foreign_count_capped: bool


def _scan(root: Path) -> _Scan:
    """Every file under ``root``, against the manifest of its nearest folder (``root``'s, or a subfolder's own)."""
    own, foreign, edited, manifests = {}, [], [], []

    def walk(folder: Path, rel: str, base: str, entries: dict) -> bool:
        """Files of ``folder`` (``rel`` from ``root``) against ``entries``, the manifest of folder ``base``; False once capped."""
        try:
            children = sorted(os.scandir(folder), key=lambda e: e.name)
        except OSError:
            return True
        for child in children:
            child_rel = f"{rel}/{child.name}" if rel else child.name
            if child.is_dir(follow_symlinks=False):
                sub = Path(child.path)
                if (sub / MANIFEST_NAME).is_file():
                    manifests.append(child_rel)
                    if not walk(sub, child_rel, child_rel, _load(sub)["files"]):
                        return False
                elif not walk(sub, child_rel, base, entries):
                    return False
                continue
            if child.name == MANIFEST_NAME and rel == base:
                continue
            entry = entries.get(child_rel[len(base) + 1:] if base else child_rel)
            if entry is not None and child.is_file(follow_symlinks=False) and _is_own(Path(child.path), entry):
                own[child_rel] = entry
            else:
                (edited if entry is not None else foreign).append(child_rel)
                if len(foreign) + len(edited) >= _FOREIGN_COUNT_LIMIT:
                    return False
        return True

    complete = walk(root, "", "", _load(root)["files"])
    return _Scan(own, foreign, edited, tuple(manifests), not complete)


def _names(names: list[str], *, capped: bool = False) -> str:
    shown = ", ".join(names[:_NAMES_SHOWN])
    more = len(names) - _NAMES_SHOWN
    return shown + (f" and {'at least ' if capped else ''}{more} more" if more > 0 else "")


def check_output_folder(folder: str | Path, *, command: str, force: bool = False, force_option: bool = True, writes: tuple[str, ...] = (),
                        own_need_force: bool = False) -> None:
    """Refuse, before any work, to write into ``folder`` if it holds a file cubecal did not write.

    Parameters
    ----------
    folder : str or Path
        The output folder (missing or empty: fine).
    command : str
        The command about to write (``"cubecal demo"``), as the manifest records it.
    force : bool
        ``--force`` was given: the files cubecal wrote (manifest-listed, hash matching) may be replaced whatever
        command wrote them. Never a file cubecal did not write.
    force_option : bool
        Whether the command has a ``--force`` (the messages mention it only then).
    writes : tuple of str
        Names (relative to ``folder``) this run writes, if known: those cubecal wrote with another command (or, with
        ``own_need_force``, with this one) are replaced only with ``--force``.
    own_need_force : bool
        Replacing this command's own earlier files needs ``--force`` too.

    Raises
    ------
    InputError
        ``folder`` is a file; it holds files cubecal did not write, or changed since (named, with their count); or, without
        ``force``, files in ``writes`` that another command wrote.
    """
    root = Path(folder)
    if root.exists() and not root.is_dir():
        raise InputError(f"--out {root} exists and is not a folder")
    if not root.exists():
        return
    scan = _scan(root)
    if scan.foreign or scan.edited:
        bad = [f"{n} (changed since cubecal wrote it)" for n in scan.edited] + scan.foreign
        count = f"{'at least ' if scan.foreign_count_capped else ''}{len(bad)} file{'s' if len(bad) != 1 else ''}"
        hint = "move them away or choose another --out"
        if not (root / MANIFEST_NAME).is_file() and (root / "report.json").is_file():
            hint += " (outputs of cubecal before it kept manifests count as yours)"
        elif force_option:
            hint += " (--force replaces only files cubecal wrote)"
        raise InputError(f"--out {root} holds {count} cubecal did not write: {_names(bad, capped=scan.foreign_count_capped)}; {hint}")
    if force:
        return
    clash = []
    for name in writes:
        entry = scan.own.get(name)
        if entry is not None and (own_need_force or entry.get("command") != command):
            clash.append((name, entry.get("command", "cubecal")))
    if clash:
        by = sorted({c for _, c in clash})
        raise InputError(f"--out {root} already holds {_names([n for n, _ in clash])}, written by {', '.join(by)}; "
                         + ("pass --force to replace them" if force_option else "choose another --out"))


@contextlib.contextmanager
def output_folder(folder: str | Path, *, command: str | None = None, force: bool = False, force_option: bool = True,
                  writes: tuple[str, ...] = (), own_need_force: bool = False) -> Iterator[Path]:
    """Check ``folder`` (:func:`check_output_folder`), then record every atomic write under it in its manifest.

    The folder is not created here. On a normal exit, a new file under ``folder`` that was written around the
    recording (a writer that bypassed :func:`calib.atomic_write`) is a programming error: ``RuntimeError``.

    Parameters
    ----------
    folder : str or Path
        The output folder (created by the writers, if missing).
    command, force, force_option, writes, own_need_force
        As for :func:`check_output_folder`; ``command`` defaults to the :func:`output_scope`'s.

    Returns
    -------
    context manager
        Yields ``folder`` as a Path.

    Raises
    ------
    InputError
        On entry, as :func:`check_output_folder` refuses.
    """
    command = command or _scope().command
    root = Path(folder)
    check_output_folder(root, command=command, force=force, force_option=force_option, writes=writes, own_need_force=own_need_force)
    present = frozenset(_all_files(root)) if root.is_dir() else frozenset()
    token = _FOLDERS.set(_FOLDERS.get() + (_Folder(root.resolve(), command, present),))
    try:
        yield root
        if root.is_dir():
            _check_recorded(root, present)
    finally:
        _FOLDERS.reset(token)


@contextlib.contextmanager
def recording_into(folder: str | Path, *, command: str) -> Iterator[Path]:
    """Record every atomic write under ``folder`` in its own manifest, without checking the folder first.

    For a cache folder that cubecal alone fills (from worker processes too): the manifest is updated under a lock.

    Parameters
    ----------
    folder : str or Path
        The folder whose ``cubecal-manifest.json`` records the writes (the innermost active folder records a file).
    command : str
        What the entries name as their writer.

    Returns
    -------
    context manager
        Yields ``folder`` as a Path.
    """
    root = Path(folder)
    token = _FOLDERS.set(_FOLDERS.get() + (_Folder(root.resolve(), command),))
    try:
        yield root
    finally:
        _FOLDERS.reset(token)


def _all_files(root: Path) -> list[str]:
    out = []
    for dirpath, _, names in os.walk(root):
        rel = os.path.relpath(dirpath, root)
        out += [n if rel == "." else f"{Path(rel).as_posix()}/{n}" for n in names]
    return out


def _check_recorded(root: Path, present: frozenset) -> None:
    listed = set()
    for rel in [""] + [Path(os.path.relpath(d, root)).as_posix() for d, _, names in os.walk(root) if MANIFEST_NAME in names and d != str(root)]:
        base = root / rel if rel else root
        listed |= {(f"{rel}/{k}" if rel else k) for k in _load(base)["files"]}
        listed.add(f"{rel}/{MANIFEST_NAME}" if rel else MANIFEST_NAME)
    stray = sorted(set(_all_files(root)) - listed - present)
    if stray:
        raise RuntimeError(f"{root}: {', '.join(stray[:_NAMES_SHOWN])} written without calib.atomic_write, so not in {MANIFEST_NAME} (a bug)")


# ----------------------------------------------------------------- single output files


def _scope() -> _Scope:
    return _SCOPE.get() or _DEFAULT_SCOPE


@contextlib.contextmanager
def output_scope(command: str) -> Iterator[None]:
    """One command's run: the manifest entries it writes name ``command``; the single outputs it checks are recorded.

    Parameters
    ----------
    command : str
        ``"cubecal calibrate"``, say.

    Returns
    -------
    context manager
        Yields None.
    """
    token = _SCOPE.set(_Scope(command))
    try:
        yield
    finally:
        _SCOPE.reset(token)


def check_output_file(path: str | Path, *, force: bool, what: str) -> None:
    """Refuse an output file that exists, unless ``force``; then its write is recorded in its folder's manifest.

    Parameters
    ----------
    path : str or Path
        The output file.
    force : bool
        ``--force``: replace it if it exists, whoever wrote it (the user named it).
    what : str
        What it is, for the message (``"matrix file"``).

    Raises
    ------
    InputError
        ``path`` exists and ``force`` is not given (the message says whether cubecal wrote it); or its folder holds a
        ``cubecal-manifest.json`` that is not cubecal's.
    """
    path = Path(path)
    if path.name == MANIFEST_NAME:
        raise InputError(f"{what} {path}: {MANIFEST_NAME} is the name of cubecal's list of the files it wrote; choose another name")
    if path.exists() and not force:
        owner = file_owner(path) if path.is_file() else None
        listed = path.is_file() and _listed(path)
        who = f"written by {owner}" if owner else ("changed since cubecal wrote it" if listed else "cubecal did not write it")
        raise InputError(f"{what} {path} already exists; pass --force to replace it ({who})")
    if path.parent.is_dir():
        _load(path.parent)  # a manifest of that name that is not cubecal's: refused now, before any work
        _scope().planned.add(path.parent.resolve() / path.name)


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)`` and rename the result onto ``path`` (same folder, same suffix).

    A reader never sees a half-written file, and a failed ``write`` leaves ``path`` as it was. Inside an output folder
    (:func:`calib.output_folder`), or for an output checked by :func:`calib.check_output_file`, the file is recorded in
    its folder's ``cubecal-manifest.json`` (before the rename, so that a crash leaves it cubecal's).

    Parameters
    ----------
    path : str or Path
        The file to write; its folder must exist.
    write : callable(Path)
        Writes the whole file at the temporary path it is given.

    Raises
    ------
    InputError
        If the folder does not exist or ``path`` is a folder.
    """
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise InputError(f"output {path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise InputError(f"output {path}: is a folder, expected a file name")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
    try:
        write(tmp_path)
        token = _before_replace(path, tmp_path)  # record it in its folder's manifest, if cubecal is writing that folder
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    _after_replace(token)


# ----------------------------------------------------------------- recording (from calib.atomic_write)


def _target(path: Path) -> tuple[Path, str, _Folder | None] | None:
    """``(root, relative name, folder)`` of the manifest that records a write of ``path``, or None (not recorded)."""
    if path.name == MANIFEST_NAME:
        return None
    full = path.parent.resolve() / path.name
    best = None
    for f in _FOLDERS.get():
        if full.is_relative_to(f.root) and (best is None or len(f.root.parts) > len(best.root.parts)):
            best = f
    if best is not None:
        return best.root, full.relative_to(best.root).as_posix(), best
    if full in _scope().planned:
        return full.parent, full.name, None
    return None


def _command_of(folder: _Folder | None) -> str:
    return folder.command if folder is not None else _scope().command


def _before_replace(path: Path, tmp: Path):
    """Record ``tmp``'s content as ``path``'s, keeping the old content's hash until the rename is done; a token for :func:`_after_replace`."""
    target = _target(path)
    if target is None:
        return None
    root, rel, folder = target
    sha, size = _sha256(tmp), tmp.stat().st_size
    with _locked(root):
        doc = _load(root)
        old = doc["files"].get(rel)
        entry = {"sha256": sha, "size": size, "command": _command_of(folder), "written_utc": _now()}
        if old is not None and not old.get("log") and path.exists():
            entry.update(previous_sha256=old["sha256"], previous_size=old["size"])
        _prune(root, doc)  # (before the new entry: its file is not there yet)
        doc["files"][rel] = entry
        _save(root, doc)
    return root, rel


def _after_replace(token) -> None:
    if token is None:
        return
    root, rel = token
    with _locked(root):
        doc = _load(root)
        before = json.dumps(doc["files"], sort_keys=True)
        entry = doc["files"].get(rel)
        if entry is not None and "previous_sha256" in entry:
            del entry["previous_sha256"], entry["previous_size"]
        _prune(root, doc)
        if json.dumps(doc["files"], sort_keys=True) != before:
            _save(root, doc)


def _prune(root: Path, doc: dict) -> None:
    """Drop the entries of files that are gone (a staging file moved, a log restarted)."""
    for rel in [r for r in doc["files"] if not (root / r).exists()]:
        del doc["files"][rel]


def replace_output(src: str | Path, dst: str | Path) -> None:
    """Move the finished file ``src`` onto ``dst`` (``os.replace``, same file system), recorded like an atomic write.

    For staged outputs: files written in a hidden folder beside ``dst`` and moved into place once all are done.

    Parameters
    ----------
    src : str or Path
        The finished file.
    dst : str or Path
        Where it goes (replaced if it exists).
    """
    src, dst = Path(src), Path(dst)
    token = _before_replace(dst, src)
    os.replace(src, dst)
    _after_replace(token)


def append_output(path: str | Path, text: str) -> None:
    """Append ``text`` to the log ``path`` (created if missing), flushed to disk, and record it in the manifest.

    The manifest lists a log with the bytes cubecal had written; the file stays cubecal's while it starts with them,
    so an append cut by an interruption (or not yet recorded) does not make it the user's.

    Parameters
    ----------
    path : str or Path
        The log (a ``.jsonl``, say).
    text : str
        What to append (its lines with their newlines), UTF-8.
    """
    path = Path(path)
    data = text.encode("utf-8")
    target = _target(path)
    if target is None:
        with open(path, "ab") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        return
    root, rel, folder = target
    size_now = path.stat().st_size if path.exists() else 0
    cached = folder.log_hashes.get(rel) if folder is not None else None
    if cached is not None and cached[0] == size_now:
        h = cached[1]
    else:
        h = hashlib.sha256()
        if size_now:
            with open(path, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
        with _locked(root):  # listed before the first byte is written: an interrupted first append is still cubecal's
            doc = _load(root)
            old = doc["files"].get(rel)
            if old is None or not old.get("log") or size_now == 0:
                doc["files"][rel] = {"sha256": h.hexdigest(), "size": size_now, "command": _command_of(folder), "written_utc": _now(), "log": True}
                _save(root, doc)
    with open(path, "ab") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    h.update(data)
    with _locked(root):
        doc = _load(root)
        doc["files"][rel] = {"sha256": h.hexdigest(), "size": size_now + len(data), "command": _command_of(folder), "written_utc": _now(), "log": True}
        _save(root, doc)
    if folder is not None:
        folder.log_hashes[rel] = (size_now + len(data), h)
