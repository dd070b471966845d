"""The layout's rules, checked on the imports themselves (parsed with ``ast``, including imports inside functions).

1. No import cycle between sim's modules, nor between its subpackages.
2. ``sim.sensors`` imports nothing of ``sim.cell``, and ``sim.cell`` nothing of ``sim.sensors``.
3. No package imports another package's private module (``calib._io``, ``robots._zoo``), nor a private name of
   another module of sim.
4. ``import sim.cli`` loads none of the twin's heavy dependencies.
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


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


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


def graph() -> dict[str, set[str]]:
    known = modules()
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


def private_module(module: str) -> bool:
    return any(part.startswith("_") and part != "__init__" and part != "__main__" for part in module.split("."))


def test_no_package_imports_another_packages_private_module() -> None:
    known = modules()
    bad = []
    for name, path in known.items():
        own = name.split(".")[0]
        for source, imported in imports_of(name, path):
            target = resolve(source, imported, known) or source
            top = target.split(".")[0]
            if top in PACKAGES and top != own and private_module(target):
                bad.append(f"{name} imports {target}")
    assert not bad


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
