"""Lazy public names for a package's `__init__` (PEP 562): `from stabilizer.arm import
ik_planar` works, but importing the package imports none of its modules, so a command's
`--help` loads only what that command needs (docs/architecture.md, "Start in a blink").

    # stabilizer/arm/__init__.py
    from clikit.lazy import lazy_exports
    _HOMES = {"ik_planar": "stabilizer.arm.kinematics", "ArmModel": "stabilizer.arm.model"}
    __all__ = sorted(_HOMES)
    __getattr__, __dir__ = lazy_exports(__name__, _HOMES)

Example (a module of the standard library as the home):

    >>> getattr_, dir_ = lazy_exports("pkg", {"sqrt": "math"})
    >>> getattr_("sqrt")(16.0)
    4.0
    >>> dir_()
    ['sqrt']
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, homes: dict[str, str]
                 ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module-level `__getattr__` and `__dir__` of `package`: each name in `homes` is
    imported from its home module on first use."""

    def __getattr__(name: str) -> object:
        if name not in homes:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(homes[name]), name)

    def __dir__() -> list[str]:
        return sorted(homes)

    return __getattr__, __dir__
