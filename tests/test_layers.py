"""The dependency rule of docs/architecture.md, checked on the source: which unit (package or
sub-package) may import which, no module cycle (lazy imports included), and nothing `sim`
reaches imports the hardware SDK. A unit is a package's own modules: `stabilizer` is
`stabilizer/*.py`, `stabilizer.arm` is `stabilizer/arm/*.py`, and so on."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("clikit", "sysid", "predict", "stabilizer", "sim")

LIBRARY = {"stabilizer", "stabilizer.dynamixel", "stabilizer.arm", "stabilizer.vision",
           "stabilizer.session", "stabilizer.devices"}
"""The parts of `stabilizer` the simulator builds on (never the control core or the app)."""

ALLOWED = {
    "clikit": set(),
    "sysid": {"clikit"},
    "sysid.kincal": {"clikit"},
    "predict.learned": {"clikit"},
    "predict": {"clikit", "predict.learned"},
    "stabilizer": set(),
    "stabilizer.dynamixel": {"stabilizer"},
    "stabilizer.arm": {"clikit", "sysid", "sysid.kincal", "stabilizer", "stabilizer.dynamixel"},
    "stabilizer.vision": {"clikit", "stabilizer"},
    "stabilizer.control": {"clikit", "sysid", "predict", "predict.learned", "stabilizer",
                           "stabilizer.arm"},
    "stabilizer.session": {"clikit", "stabilizer", "stabilizer.vision", "stabilizer.control"},
    "stabilizer.devices": {"clikit", "stabilizer", "stabilizer.dynamixel", "stabilizer.arm",
                           "stabilizer.vision", "stabilizer.session"},
    "stabilizer.errmodel": {"clikit", "sysid", "sysid.kincal", "predict", "predict.learned",
                            "stabilizer", "stabilizer.arm", "stabilizer.control",
                            "stabilizer.session"},
    "sim": {"clikit", "sysid", "sysid.kincal", "predict", "predict.learned"} | LIBRARY,
    "stabilizer.app": None,  # the composition root: any unit, `sim` included
    "stabilizer.sweep": {"clikit", "stabilizer", "stabilizer.app"},
}
"""unit -> the units it may import (besides itself). Only the application imports `sim`."""
DOTTED = re.compile(rf"(?:{'|'.join(PACKAGES)})(?:\.[A-Za-z_]\w*)+")


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def all_modules(root: Path = ROOT) -> dict[str, Path]:
    return {module_name(f, root): f for p in PACKAGES for f in sorted((root / p).rglob("*.py"))}


def imported_names(path: Path, name: str) -> set[str]:
    """Every module name a file imports, anywhere in it (lazy imports, TYPE_CHECKING blocks, and
    strings that name one of our modules, as `importlib.import_module` and
    `clikit.lazy.lazy_exports` take them), relative imports resolved."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and DOTTED.fullmatch(node.value)):
            out.add(node.value)  # importlib.import_module("..."), lazy_exports homes
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> our modules it imports (a name resolves to its longest module prefix; a
    submodule import also runs its packages' __init__, which is an edge too)."""
    graph = {}
    for name, path in modules.items():
        edges = set()
        for target in imported_names(path, name):
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                edges.add(target)
        graph[name] = edges
    return graph


def unit_of(module: str, modules: dict[str, Path]) -> str:
    """The package whose own module this is (the package itself for an __init__)."""
    if modules[module].name == "__init__.py":
        return module
    return module.rpartition(".")[0] or module


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one node (or a self-loop)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def rule_violations(modules: dict[str, Path]) -> list[str]:
    graph = import_graph(modules)
    wrong = []
    for name, targets in graph.items():
        unit = unit_of(name, modules)
        if unit not in ALLOWED:
            wrong.append(f"{name}: unit {unit} is not in the rule (tests/test_layers.py ALLOWED)")
            continue
        allowed = ALLOWED[unit]
        for target in sorted(targets):
            other = unit_of(target, modules)
            if other == unit or allowed is None or other in allowed:
                continue
            # importing a submodule runs its parents' __init__: a unit may always do that
            if modules[target].name == "__init__.py" and unit.startswith(target + "."):
                continue
            wrong.append(f"{name} imports {target}: {unit} may not import {other}")
    return wrong


def reaches(graph: dict[str, set[str]], modules: dict[str, Path], start: set[str]) -> set[str]:
    seen, todo = set(), list(start)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(graph.get(m, ()))
    return seen


def test_every_unit_imports_only_what_the_rule_allows():
    wrong = rule_violations(all_modules())
    assert not wrong, "\n".join(wrong)


def test_the_unit_rule_itself_has_no_cycle():
    graph = {u: set(a or ()) for u, a in ALLOWED.items()}
    assert not strongly_connected(graph)


def test_no_module_cycle():
    cycles = strongly_connected(import_graph(all_modules()))
    assert not cycles, cycles


def test_nothing_sim_reaches_imports_the_hardware_sdk():
    modules = all_modules()
    graph = import_graph(modules)
    reached = reaches(graph, modules, {m for m in modules if m.split(".")[0] == "sim"})
    bad = sorted(m for m in reached if any(n.split(".")[0] == "dynamixel_sdk"
                                          for n in imported_names(modules[m], m)))
    assert not bad, bad


def test_the_checks_fail_on_a_cycle_and_on_sim_from_the_library(tmp_path):
    for p in PACKAGES:
        for f in (ROOT / p).rglob("*.py"):
            dst = tmp_path / f.relative_to(ROOT)
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_text(f.read_text(encoding="utf-8"), encoding="utf-8")
    assert not strongly_connected(import_graph(all_modules(tmp_path)))
    assert not rule_violations(all_modules(tmp_path))
    kinematics = tmp_path / "stabilizer" / "arm" / "kinematics.py"
    kinematics.write_text(kinematics.read_text() + "\n\ndef _late():\n"
                          "    from stabilizer.arm.model import ArmModel  # noqa\n")
    assert ["stabilizer.arm.kinematics", "stabilizer.arm.model"] in strongly_connected(
        import_graph(all_modules(tmp_path)))
    tracker = tmp_path / "stabilizer" / "vision" / "tracker.py"
    tracker.write_text(tracker.read_text() + "\nimport sim.world  # noqa\n")
    assert ("stabilizer.vision.tracker imports sim.world: stabilizer.vision may not import sim"
            in rule_violations(all_modules(tmp_path)))
