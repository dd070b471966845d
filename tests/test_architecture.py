"""The layout's rules, checked on the imports themselves (parsed with ``ast``, including imports inside functions).

A *room* is a package's subpackage (``calib.io``, ``sim.cell``) or a module at the package's top (``calib.errors``,
``robots._zoo``); ``robots`` has no subpackages, so each of its modules is a room. In ``calib``, ``robots`` and ``sim``:

1. No import cycle between modules, nor between rooms.
2. No module imports another room's private module (``calib.io._points`` from outside ``calib.io``) or private name
   (``from calib.io import _x``); a room is entered through its ``__init__`` (its ``__all__``). Across packages
   the same holds: ``sim`` imports ``calib``'s and ``robots``' public names only.
3. ``calib`` imports neither ``sim`` nor ``robots`` (it must run on a cell PC without them).
4. ``sim.sensors`` imports nothing of ``sim.cell``, and ``sim.cell`` nothing of ``sim.sensors``; the twin's layers
   import downwards only.
5. ``import sim.cli`` loads none of the twin's heavy dependencies.

The checker is itself tested, on a small package written into ``tmp_path`` with a cycle and a private import.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("calib", "robots", "sim")
HEAVY = ("pybullet", "pinocchio", "rerun", "dask", "pyarrow", "matplotlib", "open3d", "cv2")


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    return {module_name(p, root): p for package in packages for p in sorted((root / package).rglob("*.py"))}


def imports_of(name: str, path: Path) -> list[tuple[str, str | None]]:
    """(imported module, imported name or None) for every import in the file, at any depth."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            out += [(source, alias.name) for alias in node.names]
    return out


def resolve(source: str, name: str | None, known: dict[str, Path]) -> str | None:
    """The project module an import refers to (``from pkg import mod`` names the module ``pkg.mod``)."""
    if name is not None and f"{source}.{name}" in known:
        return f"{source}.{name}"
    if source in known:
        return source
    return None


def graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, set[str]]:
    known = modules(root, packages)
    edges: dict[str, set[str]] = {m: set() for m in known}
    for name, path in known.items():
        for source, imported in imports_of(name, path):
            target = resolve(source, imported, known)
            if target is not None and target != name:
                edges[name].add(target)
    return edges


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (found := visit(node)):
            return found
    return None


def room_of(module: str, known: dict[str, Path]) -> str:
    """``calib.io._points`` -> ``calib.io`` (a subpackage is a room); ``calib.errors``, ``robots._zoo`` -> ``calib``, ``robots``
    (a package's top-level modules form its root room)."""
    parts = module.split(".")
    sub = ".".join(parts[:2])
    if len(parts) >= 2 and known.get(sub, Path()).name == "__init__.py":
        return sub
    return parts[0]


def without_lazy_package_faces(edges: dict[str, set[str]], packages: tuple[str, ...]) -> dict[str, set[str]]:
    """A package's ``__init__`` gathers its rooms' public names; no module of the package imports the package itself
    (checked in :func:`package_self_imports`), so the face's edges cannot close a cycle and are left out."""
    return {m: (set() if m in packages else {t for t in ts if t not in packages}) for m, ts in edges.items()}


def package_self_imports(edges: dict[str, set[str]], packages: tuple[str, ...]) -> list[str]:
    return sorted(f"{m} imports {m.split('.')[0]}" for m, ts in edges.items() for t in ts if t in packages and m.split(".")[0] == t and m != t)


def module_cycle(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> list[str] | None:
    return find_cycle(without_lazy_package_faces(graph(root, packages), packages))


def room_graph(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, set[str]]:
    known = modules(root, packages)
    edges = without_lazy_package_faces(graph(root, packages), packages)
    rooms: dict[str, set[str]] = {}
    for module, targets in edges.items():
        here = room_of(module, known)
        rooms.setdefault(here, set())
        for target in targets:
            there = room_of(target, known)
            if there != here:
                rooms[here].add(there)
    return rooms


def private_module(module: str) -> bool:
    return any(part.startswith("_") and part != "__init__" and part != "__main__" for part in module.split("."))


def private_imports_across_rooms(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> list[str]:
    """``"a imports b"`` for every import of another room's private module or of a private name of another room's module."""
    known = modules(root, packages)
    bad = []
    for name, path in known.items():
        here = room_of(name, known)
        for source, imported in imports_of(name, path):
            target = resolve(source, imported, known)
            if target is None:
                continue
            there = room_of(target, known)
            if there == here:
                continue
            if private_module(target[len(there):]):
                bad.append(f"{name} imports {target}")
            elif imported and imported.startswith("_") and target == source:
                bad.append(f"{name} imports {target}.{imported}")
    return sorted(set(bad))


def imports_of_packages(package: str, forbidden: tuple[str, ...], root: Path = ROOT) -> list[str]:
    """``"module imports X"`` for every import (at any depth) in ``package`` of a module of the ``forbidden`` packages."""
    bad = []
    for name, path in modules(root, (package,)).items():
        for source, _ in imports_of(name, path):
            if source and source.split(".")[0] in forbidden:
                bad.append(f"{name} imports {source}")
    return sorted(set(bad))


# ------------------------------------------------------------------------------------------- the checker, tested

def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_finds_a_cycle_and_private_imports_in_a_synthetic_package(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pkg/__init__.py": "from .alpha import a\nfrom .beta import b\n",
        "pkg/alpha/__init__.py": "from ._one import a\n",
        "pkg/alpha/_one.py": "def a():\n    from ..beta._two import b  # a private module of another room, inside a function\n    return b\n",
        "pkg/beta/__init__.py": "from ._two import b, _hidden\n",
        "pkg/beta/_two.py": "from ..alpha import a\n_hidden = 1\ndef b():\n    return a\n",
        "pkg/gamma.py": "from .beta import _hidden\nimport other.thing\n",
        "other/__init__.py": "",
        "other/thing.py": "",
    })
    packages = ("pkg", "other")
    cycle = module_cycle(tmp_path, packages)
    assert cycle is not None and {"pkg.alpha._one", "pkg.beta._two"} <= set(cycle), cycle
    rooms = room_graph(tmp_path, packages)
    assert rooms["pkg.alpha"] == {"pkg.beta"} and rooms["pkg.beta"] == {"pkg.alpha"}
    assert find_cycle(rooms) is not None
    assert private_imports_across_rooms(tmp_path, packages) == ["pkg.alpha._one imports pkg.beta._two", "pkg.gamma imports pkg.beta._hidden"]
    assert imports_of_packages("pkg", ("other",), tmp_path) == ["pkg.gamma imports other.thing"]


def test_the_checker_passes_a_clean_synthetic_package(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pkg/__init__.py": "from .alpha import a\nfrom .beta import b\n",
        "pkg/alpha/__init__.py": "from ._one import a\n",
        "pkg/alpha/_one.py": "from ._low import helper\ndef a():\n    return helper()\n",
        "pkg/alpha/_low.py": "def helper():\n    return 1\n",
        "pkg/beta/__init__.py": "from ._two import b\n",
        "pkg/beta/_two.py": "from ..alpha import a\ndef b():\n    return a()\n",
    })
    packages = ("pkg",)
    assert module_cycle(tmp_path, packages) is None
    assert find_cycle(room_graph(tmp_path, packages)) is None
    assert private_imports_across_rooms(tmp_path, packages) == []


# ------------------------------------------------------------------------------------------- the project

def test_no_import_cycle_between_modules() -> None:
    assert module_cycle() is None


def test_no_module_imports_its_own_package_face() -> None:
    assert package_self_imports(graph(), PACKAGES) == []


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle_between_rooms(package: str) -> None:
    rooms = {r: {t for t in ts if t.split(".")[0] == package} for r, ts in room_graph().items() if r.split(".")[0] == package}
    assert find_cycle(rooms) is None, rooms


def test_no_private_import_across_rooms() -> None:
    assert private_imports_across_rooms() == []


def test_calib_imports_neither_sim_nor_robots() -> None:
    assert imports_of_packages("calib", ("sim", "robots")) == []


def test_calib_is_in_rooms_that_show_the_method() -> None:
    rooms = {p.name for p in (ROOT / "calib").iterdir() if (p / "__init__.py").is_file()}
    assert {"geometry", "target", "cameras", "io", "detect", "solve", "arm", "pipeline", "exports", "cli"} <= rooms
    # Below the rooms, two public modules every room may import: the domain errors and the Open3D loader.
    assert sorted(p.name for p in (ROOT / "calib").glob("*.py")) == ["__init__.py", "errors.py", "o3d_loader.py"]
    for room in rooms:
        face = __import__(f"calib.{room}", fromlist=["__all__"])
        assert face.__all__ and all(hasattr(face, n) for n in face.__all__), room
        assert not [n for n in face.__all__ if n.startswith("_")], room


def sim_modules(edges: dict[str, set[str]]) -> list[str]:
    return [m for m in edges if m.startswith("sim.")]


def subpackage(module: str) -> str:
    """``sim.cell.scene`` -> ``sim.cell``; ``sim`` itself and its top-level modules stand for themselves."""
    parts = module.split(".")
    return ".".join(parts[:2])


def test_the_finder_sees_imports_inside_functions() -> None:
    tree = graph()
    # sim.twin.views imports the touching program inside derive_defaults only.
    assert "sim.cell.touch" in tree["sim.twin.views"]


def test_no_import_cycle_between_sim_modules() -> None:
    edges = graph()
    sim_only = {m: {t for t in edges[m] if t.startswith("sim")} for m in edges if m.startswith("sim")}
    # The package's __init__ imports its modules lazily for its public names; the modules never import ``sim`` itself.
    sim_only["sim"] = set()
    assert find_cycle(sim_only) is None


def test_no_import_cycle_between_sim_subpackages() -> None:
    edges = graph()
    packages: dict[str, set[str]] = {}
    for module in sim_modules(edges):
        for target in edges[module]:
            if target.startswith("sim.") and subpackage(target) != subpackage(module):
                packages.setdefault(subpackage(module), set()).add(subpackage(target))
    assert find_cycle(packages) is None, packages


@pytest.mark.parametrize(("low", "other"), [("sim.sensors", "sim.cell"), ("sim.cell", "sim.sensors")])
def test_the_cell_and_the_sensors_do_not_know_each_other(low: str, other: str) -> None:
    edges = graph()
    bad = {m: sorted(t for t in edges[m] if subpackage(t) == other) for m in edges if subpackage(m) == low}
    assert not {m: t for m, t in bad.items() if t}


@pytest.mark.parametrize(("package", "layers"), [
    ("sim.cell", {"sim.cell"}),
    ("sim.sensors", {"sim.sensors"}),
    ("sim.twin", {"sim.twin", "sim.cell", "sim.sensors"}),
])
def test_the_layers_import_downwards_only(package: str, layers: set[str]) -> None:
    edges = graph()
    bad = {m: sorted(t for t in edges[m] if t.startswith("sim.") and subpackage(t) not in layers) for m in edges if subpackage(m) == package}
    assert not {m: t for m, t in bad.items() if t}


def test_sim_modules_import_no_private_name_of_another_module() -> None:
    known = modules()
    bad = []
    for name, path in known.items():
        if not name.startswith("sim"):
            continue
        for source, imported in imports_of(name, path):
            if imported and imported.startswith("_") and source in known and source != name:
                bad.append(f"{name} imports {source}.{imported}")
    assert not bad


def test_sim_and_robots_export_their_public_api() -> None:
    import robots
    import sim

    for name in ("TwinConfig", "TwinResult", "run_twin", "ResolvedCell", "resolve_cell", "TargetPlacement", "CameraProfile",
                 "PROFILES", "get_profile", "RobotErrorModel", "ScanOptions", "SweepSpec", "run_sweep", "summarise",
                 "camera_repeatability", "robot_repeatability", "calibration_error", "compare_cameras", "error_budget"):
        assert name in sim.__all__ and name in dir(sim)
        assert getattr(sim, name) is not None
    for name in sim.__all__:
        assert getattr(sim, name).__doc__, name
    assert "LRMATE_TORCH" in robots.__all__


def test_importing_the_cli_loads_no_heavy_dependency(capsys) -> None:
    code = f"import sys, sim.cli; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT,
                         env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == ""
    with pytest.raises(SystemExit) as exit_info:  # and the entry point answers: its help, exit 0
        __import__("sim.cli", fromlist=["main"]).main(["--help"])
    assert exit_info.value.code == 0
    assert "usage: cubecal" in capsys.readouterr().out
