"""How the exports' public functions are made: each format's one builder and one writer, and the names that fix the kind.

Each format (:mod:`._ros2`, :mod:`._easy_handeye`, :mod:`._urdf`) has one builder and one writer that take ``kind=``
and the frames. The names users call fix the kind: ``urdf_origin_snippet(base_from_camera, ...)`` is
``export_urdf_text(base_from_camera, kind="base_from_camera", parent_frame="base", ...)``, and the mount-parented
names call the parent frame ``mount_link``. :func:`kind_functions` makes a kind's builder and writer, each with a
signature of its own (for ``help``, :func:`inspect.signature` and Sphinx) and a numpydoc docstring; :func:`one_writer`
gives a format's writer its builder's options.

A docstring in the source is the function's own prose (what it is, what it is for); its ``Parameters``,
``Returns`` and ``Raises`` are assembled here, from one text per parameter (``_ENTRIES``) and the words in which the
formats differ (a format's :class:`ExportFormat`: what its file calls each frame, what it says of a
capture-pose-only transform, what its builder returns for each kind).
"""

from __future__ import annotations

import functools
import inspect
import textwrap
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from ._common import BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, _BASE_FRAME

__all__ = ["ExportFormat", "documented", "one_writer", "kind_functions"]

_DOC_WIDTH = 112  # characters of a generated docstring line at the most, indentation included

#: What a kind's names call the one functions' parameters: the transform by its kind, a mount's parent ``mount_link``.
_RENAMED = {
    BASE_FROM_CAMERA: {"parent_from_child": BASE_FROM_CAMERA},
    MOUNT_FROM_CAMERA: {"parent_from_child": MOUNT_FROM_CAMERA, "parent_frame": "mount_link"},
}
#: The one functions' parameters a kind's names leave out: the kind, the other kind's options, and (never taken by the
#: base-parented names) a note.
_LEFT_OUT = {
    BASE_FROM_CAMERA: ("kind", "replaces_joint", "note"),
    MOUNT_FROM_CAMERA: ("kind", "capture_pose_only", "eye_on_hand", "joint_name"),
}
#: A kind's names' defaults: the base-parented transform's parent is the robot base.
_KIND_DEFAULTS = {BASE_FROM_CAMERA: {"parent_frame": _BASE_FRAME}, MOUNT_FROM_CAMERA: {}}

#: What the parent frame is, by kind (None: the one builder and writer, which take the kind).
_PARENT_IS = {
    None: "the robot base frame (``base_from_camera``) or the arm link that carries the camera (``mount_from_camera``; "
          "not ``child_frame``)",
    BASE_FROM_CAMERA: "the robot base frame",
    MOUNT_FROM_CAMERA: "the arm link that carries the camera (``link_3`` on the LR Mate, ``forearm_link`` on a UR)",
}

#: One entry per parameter: its type on the first line, then its text, in which ``{...}`` stands for the words of the
#: kind and the format (see ``_fields``). ", optional" is added to the type where the default is None.
_ENTRIES = {
    "path": "str or Path\nOutput file; its folder must exist. It is written atomically (a temporary file beside it, "
            "renamed), so a failed write leaves no partial file and never truncates an existing one.",
    "transform": "(4, 4) float array\nPose of ``child_frame`` in ``{parent}``{constant}: it maps ``child_frame`` "
                 "coordinates to ``{parent}`` coordinates. Translation in metres.",
    "kind": "str\nWhat it holds: ``base_from_camera`` (valid at the capture pose only; ``parent_frame`` the robot base) "
            "or ``mount_from_camera`` (valid at every pose; ``parent_frame`` the mount link).",
    "parent_frame": "str\n{parent_field}: {parent_is}.",
    "child_frame": "str\n{child_field}: the camera optical frame (x right, y down, z forward).",
    "replaces_joint": "str\n{mount_only}The robot URDF's nominal joint whose child is ``child_frame`` "
                      "(``camera_mount-camera_optical`` in cubecal's robots): {replaces}.",
    "program": "str\nWhat writes it, for {written_by_field}: ``cubecal calibrate``, say (the package version is added).",
    "note": "str\nMore comment lines, last (the calibration's provenance: how the capture joints were read){note_rule}.",
}


@dataclass(frozen=True)
class ExportFormat:
    """The words in which one format's docstrings differ from another's.

    Attributes
    ----------
    parent_field, child_field : str, or dict of str by kind
        What the file calls the parent and the child frame (``header.frame_id``; by kind where it differs, None
        the key of the one builder and writer), at the start of the frames' entries.
    written_by_field : str
        Where the file says what wrote it (``written_by``).
    replaces : str
        What the format does with ``replaces_joint``.
    entries : dict of str
        The entries of the format's own options (``capture_pose_only``, ``joint_name``, ``extra``), written as
        ``_ENTRIES`` are; ``{base_only}`` stands for "``base_from_camera`` only." in the one builder's and writer's.
    note_rule : str
        What a ``note`` may not hold, after a semicolon, or "".
    returns : dict of str by kind
        What the builder returns for a ``base_from_camera`` and for a ``mount_from_camera`` (the one builder's
        ``Returns`` says both).
    raises, raises_one : tuple of str
        More causes of ``InputError``: of every function of the format, and of the one builder and writer only.
    """

    parent_field: str | Mapping[str | None, str]
    child_field: str
    written_by_field: str
    replaces: str
    returns: Mapping[str, str]
    entries: Mapping[str, str] = field(default_factory=dict)
    note_rule: str = ""
    raises: tuple[str, ...] = ()
    raises_one: tuple[str, ...] = ()


def _by_kind(words: str | Mapping[str | None, str], kind: str | None) -> str:
    return words if isinstance(words, str) else words[kind]


def _fields(fmt: ExportFormat, kind: str | None) -> dict[str, str]:
    """The words that stand for ``{...}`` in the entries of ``fmt``'s functions of ``kind``."""
    return {
        "parent": _RENAMED.get(kind, {}).get("parent_frame", "parent_frame"),
        "constant": ", constant for all joint angles" if kind == MOUNT_FROM_CAMERA else "",
        "parent_is": _PARENT_IS[kind],
        "parent_field": _by_kind(fmt.parent_field, kind),
        "child_field": _by_kind(fmt.child_field, kind),
        "written_by_field": fmt.written_by_field,
        "replaces": fmt.replaces,
        "note_rule": fmt.note_rule,
        "base_only": f"``{BASE_FROM_CAMERA}`` only. " if kind is None else "",
        "mount_only": f"``{MOUNT_FROM_CAMERA}`` only. " if kind is None else "",
    }


def _paragraph(text: str) -> str:
    """``text`` as the indented body of a numpydoc entry."""
    return textwrap.fill(text, _DOC_WIDTH, initial_indent="    ", subsequent_indent="    ", break_on_hyphens=False)


def _entry(parameter: inspect.Parameter, fmt: ExportFormat, kind: str | None) -> str:
    """The numpydoc entry of one parameter: ``name : type`` and its text."""
    if parameter.name in (BASE_FROM_CAMERA, MOUNT_FROM_CAMERA, "parent_from_child"):
        key = "transform"
    else:
        key = "parent_frame" if parameter.name == "mount_link" else parameter.name
    type_text, _, text = {**_ENTRIES, **fmt.entries}[key].partition("\n")
    optional = ", optional" if parameter.default is None else ""
    return f"{parameter.name} : {type_text}{optional}\n{_paragraph(text.format_map(_fields(fmt, kind)))}"


def _returns(signature: inspect.Signature, fmt: ExportFormat, kind: str | None) -> str:
    """The ``Returns`` section of a builder (a writer returns None: no section)."""
    if signature.return_annotation in ("None", None):
        return ""
    texts = [fmt.returns[kind]] if kind else [f"For ``{k}``: {text[0].lower()}{text[1:]}" for k, text in fmt.returns.items()]
    return f"Returns\n-------\n{signature.return_annotation}\n" + "\n\n".join(_paragraph(t) for t in texts) + "\n\n"


def _raises(signature: inspect.Signature, fmt: ExportFormat, kind: str | None) -> str:
    """The ``Raises`` section: the causes every export refuses, the format's, and a writer's own."""
    names = signature.parameters
    causes = ["an unknown kind"] if kind is None else []
    causes += ["a transform that is not a finite rigid 4x4", "a name that is not a plain ROS name"]
    if kind != BASE_FROM_CAMERA:
        causes.append("a mount link that is the child frame")
    causes += [*fmt.raises, *(fmt.raises_one if kind is None else ())]
    if "extra" in names:
        causes.append("an ``extra`` key that clashes with the transform's own or is not JSON-serialisable")
    if "path" in names:
        causes.append("a missing output folder")
    text = ", ".join(causes[:-1]) + ", or " + causes[-1] + "."
    text = text[0].upper() + text[1:] + (" Nothing is written then." if "path" in names else "")
    return f"Raises\n------\nInputError\n{_paragraph(text)}"


def _document(doc: str | None, signature: inspect.Signature, fmt: ExportFormat, kind: str | None) -> str | None:
    """``doc`` (the function's prose), then its ``Parameters`` (from ``signature``), ``Returns`` and ``Raises``.

    None stays None (``python -OO`` drops the docstrings).
    """
    if doc is None:
        return None
    entries = "\n".join(_entry(p, fmt, kind) for p in signature.parameters.values())
    return (
        f"{inspect.cleandoc(doc)}\n\nParameters\n----------\n{entries}\n\n"
        f"{_returns(signature, fmt, kind)}{_raises(signature, fmt, kind)}\n"
    )


def _bind(signature: inspect.Signature, name: str, args: tuple, kwargs: dict) -> inspect.BoundArguments:
    """``signature.bind``, with the TypeError of a wrong call naming the function as Python's own does."""
    try:
        return signature.bind(*args, **kwargs)
    except TypeError as exc:
        raise TypeError(f"{name}(): {exc}") from None


def documented(fmt: ExportFormat) -> Callable[[Callable], Callable]:
    """Decorate a format's one builder: add its ``Parameters``, ``Returns`` and ``Raises`` to its docstring."""

    def decorate(build: Callable) -> Callable:
        build.__doc__ = _document(build.__doc__, inspect.signature(build), fmt, None)
        return build

    return decorate


def _writer_signature(build: inspect.Signature, write: Callable) -> inspect.Signature:
    """``path``, then ``build``'s parameters, with ``write``'s own options in place of ``build``'s of the same name and
    after them the others. ``write`` is (or wraps) ``write(path, parent_from_child, *, <own options>, **options)``."""
    own = inspect.signature(inspect.unwrap(write))
    added = [p for name, p in own.parameters.items() if p.kind is p.KEYWORD_ONLY and name not in build.parameters]
    parameters = [own.parameters["path"], *(own.parameters.get(name, p) for name, p in build.parameters.items()), *added]
    return own.replace(parameters=parameters)


def one_writer(build: Callable, fmt: ExportFormat) -> Callable[[Callable], Callable]:
    """Decorate ``write(path, parent_from_child, *, <its own options>, **options)``, which writes what ``build`` builds.

    The function made takes ``path``, then ``build``'s parameters (with ``write``'s own options in place of
    ``build``'s of the same name, and after them the others), and refuses any other as a plain function would; its
    docstring gets ``Parameters`` and ``Raises``.
    """

    def decorate(write: Callable) -> Callable:
        signature = _writer_signature(inspect.signature(build), write)

        @functools.wraps(write)
        def checked(*args, **kwargs):
            _bind(signature, write.__name__, args, kwargs)
            return write(*args, **kwargs)

        checked.__signature__ = signature
        checked.__doc__ = _document(write.__doc__, signature, fmt, None)
        return checked

    return decorate


def _calling(one: Callable, kind: str, name: str, signature: inspect.Signature) -> Callable:
    """A function ``name`` of ``signature`` that calls ``one`` with ``kind`` and the parameters by their first names."""
    original = {new: old for old, new in _RENAMED[kind].items()}

    def function(*args, **kwargs):
        bound = _bind(signature, name, args, kwargs)
        bound.apply_defaults()
        return one(**{original.get(k, k): v for k, v in bound.arguments.items()}, kind=kind)

    function.__name__ = function.__qualname__ = name
    function.__module__ = one.__module__
    function.__signature__ = signature
    return function


def kind_functions(
    build: Callable, write: Callable, kind: str, fmt: ExportFormat, *, names: tuple[str, str], doc: str,
    defaults: Mapping[str, object] | None = None,
) -> tuple[Callable, Callable]:
    """The public builder and writer of ``kind``: a format's one builder and one writer with ``kind`` fixed.

    Parameters
    ----------
    build, write : callable
        The format's one builder, and its one writer (made by :func:`one_writer`); both take ``kind=``.
    kind : str
        ``base_from_camera`` or ``mount_from_camera``.
    fmt : ExportFormat
        The format's words, for the docstrings.
    names : (str, str)
        The builder's and the writer's names (``__name__``).
    doc : str
        The builder's docstring prose; ``Parameters``, ``Returns`` and ``Raises`` are added. The writer's says that
        it writes what the builder builds.
    defaults : dict, optional
        The builder's defaults where they are not ``build``'s, by the new names (``inspect.Parameter.empty`` makes a
        parameter required); the writer has the same, but for its own options (``write``'s, as :func:`one_writer`).

    Returns
    -------
    (callable, callable)
        The builder takes ``build``'s parameters without the kind and the options of the other kind, the transform
        named by ``kind`` and a mount's parent frame ``mount_link``; the writer takes ``path`` and the same.
    """
    defaults = {**_KIND_DEFAULTS[kind], **(defaults or {})}
    parameters = []
    for p in inspect.signature(build).parameters.values():
        if p.name in _LEFT_OUT[kind]:
            continue
        p = p.replace(name=_RENAMED[kind].get(p.name, p.name))
        if p.name in defaults:
            if p.default is None and isinstance(p.annotation, str):  # given a value, or required: no longer optional
                p = p.replace(annotation=p.annotation.removesuffix(" | None"))
            p = p.replace(default=defaults[p.name])
        parameters.append(p)
    build_signature = inspect.signature(build).replace(parameters=parameters)
    builder = _calling(build, kind, names[0], build_signature)
    builder.__doc__ = _document(doc, build_signature, fmt, kind)
    write_signature = _writer_signature(build_signature, write)
    writer = _calling(write, kind, names[1], write_signature)
    writer.__doc__ = _document(f"Write :func:`{names[0]}` to ``path``.", write_signature, fmt, kind)
    return builder, writer
