"""Every public function and class of ``calib``, ``sim`` and ``robots`` has a numpydoc docstring with its sections.

The public names are each package's ``__all__`` (``sim`` exports lazily through ``sim._EXPORTS``). A function
needs ``Parameters`` and ``Returns`` sections, where the shapes, units and frames of its arrays are stated; a
function without parameters may omit ``Parameters``, and one annotated to return ``None`` may omit ``Returns``.
A class needs an ``Attributes`` section; exception classes need only their summary. So a new public name
cannot be added undocumented.
"""

from __future__ import annotations

import importlib
import inspect

import pytest

PACKAGES = ("calib", "sim", "robots")


def _has_section(doc: str, section: str) -> bool:
    return f"{section}\n---" in doc


def _returns_none(func) -> bool:
    # Under ``from __future__ import annotations`` the annotation is the string "None".
    return inspect.signature(func).return_annotation in (None, "None")


def missing_sections(package_name: str) -> list[str]:
    """``"package.name: Section, ..."`` for every public function or class of the package lacking a section."""
    package = importlib.import_module(package_name)
    out = []
    for name in package.__all__:
        obj = getattr(package, name)
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue
            need = ["Attributes"]
        elif inspect.isfunction(obj):
            need = []
            if inspect.signature(obj).parameters:
                need.append("Parameters")
            if not _returns_none(obj):
                need.append("Returns")
        else:
            continue
        doc = inspect.getdoc(obj) or ""
        missing = [s for s in need if not _has_section(doc, s)]
        if not doc.strip():
            missing = ["summary", *missing]
        if missing:
            out.append(f"{package_name}.{name}: {', '.join(missing)}")
    return out


@pytest.mark.parametrize("package_name", PACKAGES)
def test_public_names_have_numpydoc_sections(package_name: str) -> None:
    missing = missing_sections(package_name)
    assert not missing, "public names whose docstrings lack numpydoc sections:\n" + "\n".join(missing)


def test_the_check_sees_every_kind_of_name() -> None:
    """The check is not vacuous: each package exports functions and classes that it inspects."""
    for package_name in PACKAGES:
        package = importlib.import_module(package_name)
        kinds = {("class" if inspect.isclass(o) else "function") for o in (getattr(package, n) for n in package.__all__)
                 if inspect.isclass(o) or inspect.isfunction(o)}
        assert kinds == {"class", "function"}, f"{package_name}: {kinds}"
