"""Shared options (one help text each, wherever they appear) and click types that validate.

Every type's error names the option (click prefixes ``Invalid value for '--rate':``), so a
bad value is one line and exit 2 through `clikit.run`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])

CONTEXT_SETTINGS: dict[str, Any] = {"help_option_names": ["-h", "--help"]}
"""Every command accepts -h as well as --help (pass as context_settings=)."""

JSON_HELP = "Print one JSON object on stdout (messages go to stderr)."
FORCE_HELP = "Replace existing outputs written by this tool (default: refuse)."
SEED_HELP = "Seed of every random draw: the same seed gives the same result."
DURATION_HELP = "Length of the run in seconds."


class FiniteFloat(click.FloatRange):
    """A float that is finite (no nan, inf) and optionally within [min, max]."""

    name = "finite float"

    def convert(self, value, param, ctx):
        rv = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(rv, param, ctx)

    def _describe_range(self) -> str:
        # click describes an unbounded range as "x<=None" in --help
        return "" if self.min is None and self.max is None else super()._describe_range()


POSITIVE_FLOAT = FiniteFloat(min=0.0, min_open=True)
NON_NEGATIVE_FLOAT = FiniteFloat(min=0.0)
POSITIVE_INT = click.IntRange(min=1)
NON_NEGATIVE_INT = click.IntRange(min=0)


class IntList(click.ParamType):
    """Comma-separated integers (``1,2``), each within [min, max] when given."""

    name = "integer list"

    def __init__(self, min: int | None = None, max: int | None = None) -> None:
        self.min, self.max = min, max

    def convert(self, value, param, ctx):
        if isinstance(value, list):
            return value
        try:
            items = [int(x) for x in str(value).split(",") if x.strip()]
        except ValueError:
            self.fail(f"{value!r} is not a comma-separated list of integers.", param, ctx)
        if not items:
            self.fail("empty list.", param, ctx)
        for v in items:
            if (self.min is not None and v < self.min) or (self.max is not None and v > self.max):
                lo = "" if self.min is None else f"{self.min} <= "
                hi = "" if self.max is None else f" <= {self.max}"
                self.fail(f"{v} is not in the range {lo}x{hi}.", param, ctx)
        return items


def json_option(f: F) -> F:
    """``--json`` -> parameter ``as_json``."""
    return click.option("--json", "as_json", is_flag=True, help=JSON_HELP)(f)


def force_option(f: F) -> F:
    """``--force`` -> parameter ``force``."""
    return click.option("--force", is_flag=True, help=FORCE_HELP)(f)


def seed_option(default: int = 0) -> Callable[[F], F]:
    """``--seed`` (non-negative integer) -> parameter ``seed``."""
    return click.option("--seed", type=NON_NEGATIVE_INT, default=default, show_default=True,
                        help=SEED_HELP)


def duration_option(default: float | None, max_s: float | None = None,
                    dest: str = "duration_s") -> Callable[[F], F]:
    """``--duration`` (finite seconds > 0, at most max_s) -> parameter ``dest``."""
    return click.option("--duration", dest, type=FiniteFloat(min=0.0, max=max_s, min_open=True),
                        default=default, show_default=default is not None, metavar="SECONDS",
                        help=DURATION_HELP)
