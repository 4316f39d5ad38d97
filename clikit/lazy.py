"""Lazy public names for a package's `__init__` (PEP 562): `from stabilizer.arm import
ik_planar` works, but importing the package imports none of its modules, so a command's
`--help` loads only what that command needs (docs/architecture.md).

    # stabilizer/arm/__init__.py
    from clikit.lazy import lazy_exports

    __all__, __getattr__, __dir__ = lazy_exports(__name__, {
        "stabilizer.arm.kinematics": ("ik_planar", "fk_planar"),
        "stabilizer.arm.model": ("ArmModel",),
    })

Example (a module of the standard library as the home):

    >>> names, getattr_, dir_ = lazy_exports("pkg", {"math": ("sqrt", "pi")})
    >>> names
    ['pi', 'sqrt']
    >>> getattr_("sqrt")(16.0)
    4.0
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, homes: dict[str, tuple[str, ...]]
                 ) -> tuple[list[str], Callable[[str], object], Callable[[], list[str]]]:
    """`__all__` and the module-level `__getattr__` and `__dir__` of `package`, from its
    public names grouped by their home module: each is imported on first use."""
    home_of = {name: module for module, names in homes.items() for name in names}

    def __getattr__(name: str) -> object:
        if name not in home_of:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(home_of[name]), name)

    def __dir__() -> list[str]:
        return sorted(home_of)

    return sorted(home_of), __getattr__, __dir__
