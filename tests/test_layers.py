"""The layer rule of the README's Architecture section, checked on the source: which of our
packages each package may import, and that `sim` never needs the hardware SDK."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("clikit", "sysid", "predict", "stabilizer", "sim")
ALLOWED = {
    "clikit": set(),
    "sysid": {"clikit"},
    "predict": {"clikit"},
    "stabilizer": {"clikit", "sysid", "predict"},
    "sim": {"clikit", "sysid", "predict", "stabilizer"},
}
WIRING = {"stabilizer/backends.py", "stabilizer/experiment.py"}
"""The modules that build a simulator backend for `stabilize` (lazy imports of `sim`)."""


def _imports(path: Path) -> set[str]:
    """Absolute module names imported anywhere in a file."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", OURS)
def test_package_imports_only_lower_layers(package):
    wrong = []
    for f in _files(package):
        rel = f.relative_to(ROOT).as_posix()
        allowed = ALLOWED[package] | ({"sim"} if rel in WIRING else set())
        for name in _imports(f):
            top = name.split(".")[0]
            if top in OURS and top != package and top not in allowed:
                wrong.append(f"{rel} imports {name}")
    assert not wrong, wrong


def test_sim_never_imports_the_hardware_backend_or_sdk():
    bad = [f"{f.relative_to(ROOT)} imports {n}" for f in _files("sim") for n in _imports(f)
           if n.startswith("dynamixel_sdk") or n == "stabilizer.dynamixel_backend"
           or n == "stabilizer.hardware"]
    assert not bad, bad
