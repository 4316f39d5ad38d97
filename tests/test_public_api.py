"""Every package names its public API in its `__init__`: each name resolves, lives in a module
of that package, and importing a lazy package imports none of its modules."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys

import pytest

from tests.test_layers import ROOT, all_modules

PACKAGES = sorted(name for name, f in all_modules().items() if f.name == "__init__.py")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_from_its_own_package(package):
    pkg = importlib.import_module(package)
    assert pkg.__doc__, f"{package} has no docstring"
    names = getattr(pkg, "__all__", None)
    assert names, f"{package}/__init__.py names no public API (__all__)"
    submodules = {f.stem for f in (ROOT / package.replace(".", "/")).glob("*.py")}
    shadowed = sorted(set(names) & submodules)
    assert not shadowed, f"{package} exports names of its own submodules: {shadowed}"
    for name in names:
        value = getattr(pkg, name)
        assert not inspect.ismodule(value), (name, value)
        if inspect.isfunction(value) or inspect.isclass(value):
            home = value.__module__
            assert home == package or home.startswith(package + "."), (name, home)


LAZY = [p for p in PACKAGES if "lazy_exports" in (ROOT / p.replace(".", "/") /
                                                 "__init__.py").read_text()]


def test_importing_a_lazy_package_imports_none_of_its_modules():
    code = ("import sys, importlib\n"
            f"for p in {LAZY!r}:\n"
            "    before = set(sys.modules)\n"
            "    importlib.import_module(p)\n"
            "    new = sorted(m for m in set(sys.modules) - before if m.startswith(p + '.'))\n"
            "    if new: print(p, new)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=120, check=True).stdout
    assert LAZY and not out.strip(), out
