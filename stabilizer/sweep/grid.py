"""The grid of runs of `stabilize-sweep`: axes (from its flags or a small TOML file)
expanded into cells, each cell one complete `stabilize` argument list. A cell's result is
what `stabilize ARGV --json` prints (stabilizer.sweep.cell), so every value is checked by
`stabilize`'s own option types (stabilizer.app.stabilize_cli), never by a second copy of them
here.
"""

from __future__ import annotations

import hashlib
import itertools
import shlex
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import click

import stabilizer.app.stabilize_cli as cli
from clikit import BadInput, read_option_file

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, before it joined the library
    import tomli as tomllib

CONTROLLER_FLAGS = {"ik": (), "preview": ("--preview",), "mpc": ("--mpc",)}
"""Controller name -> its `stabilize` flags: the plain eq.-1 goals (ik), the lag-aware
preview, the model-predictive goals."""

AXES = ("predictors", "horizons", "controllers", "cameras", "seeds", "motions", "replays",
        "durations")
"""The grid's axes (flags and TOML keys, plural: each holds a list, where the `stabilize`
option holds one value); `motions` and `replays` together form the source axis."""

AXIS_OPTIONS = {"predictors": "--predict", "horizons": "--horizon", "cameras": "--camera",
                "seeds": "--seed", "motions": "--motion", "replays": "--replay",
                "durations": "--duration"}
"""The `stabilize` option of each axis (controllers: CONTROLLER_FLAGS)."""

FORBIDDEN = {"--json": "the sweep adds it to every cell",
             "--compare": "a cell is one run; put `none` (and `oracle`) on the predict axis",
             "--evaluate": "a sweep runs the loop; evaluate sessions with stabilize --evaluate",
             "--log": "cells run in parallel and would write one file",
             "--plot": "cells run in parallel and would write one file; use the sweep's --plot",
             "--record": "cells run in parallel and would write one directory",
             "--force": "cells write no files",
             "--backend": "a sweep runs on the simulator (one physical arm cannot run in "
                          "parallel)"}
"""`stabilize` options a cell's fixed arguments may not hold, and why."""


def _cli_default(name: str):
    """The `stabilize` option's default (its one home is stabilizer.app.stabilize_cli)."""
    return next(p.default for p in cli.command.params if p.name == name)


@dataclass(frozen=True)
class Cell:
    """One cell: its `stabilize` arguments and the grid coordinates they came from."""

    argv: tuple[str, ...]
    source: str
    seed: int
    controller: str
    camera: str
    horizon: str
    duration_s: float
    extra: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """Stable short id of the argument list (the Dask task key and the table's cell_key)."""
        return hashlib.sha1("\0".join(self.argv).encode()).hexdigest()[:16]

    @property
    def command(self) -> str:
        """The argument list as one shell-quoted line."""
        return shlex.join(self.argv)

    @property
    def config(self) -> str:
        """The configuration without the seed and the source: what the summary groups by."""
        out, skip = [], False
        for a in self.argv:
            if skip:
                skip = False
            elif a in ("--seed", "--motion", "--replay"):
                skip = True
            else:
                out.append(a)
        return shlex.join(out)


def make_cell(predict: str, horizon: str, controller: str, camera: str, seed: int,
              source: tuple[str, str], duration: str,
              extra: Sequence[str] = ()) -> Cell:
    """The cell of one point of the grid; source is ("motion", SPEC) or ("replay", SESSION),
    duration the seconds as given (the argument text, so the cell's value is exactly it)."""
    if controller not in CONTROLLER_FLAGS:
        raise BadInput(f"controllers: must be one of {', '.join(CONTROLLER_FLAGS)}, "
                       f"got {controller!r}")
    kind, name = source
    argv = ("--predict", predict, "--horizon", horizon, *CONTROLLER_FLAGS[controller],
            "--camera", camera, "--seed", str(seed), AXIS_OPTIONS[kind + "s"], name,
            "--duration", duration, *extra)
    return Cell(argv, name, seed, controller, camera, horizon, _duration(duration), tuple(extra))


@dataclass
class Axes:
    """Values of each axis (None: not given) and the fixed arguments of every cell."""

    values: dict[str, list[str] | None] = field(default_factory=lambda: dict.fromkeys(AXES))
    extra: list[str] = field(default_factory=list)


def _split(values: Iterable[str], axis: str) -> list[str]:
    """Repeated or comma-separated values (horizon: repeated or space-separated, since
    `K_PAN,K_EXT` is one value)."""
    sep = None if axis == "horizons" else ","
    out = [v.strip() for value in values for v in str(value).split(sep)]
    return [v for v in out if v]


def _seeds(values: Iterable[str]) -> list[str]:
    """Seeds: integers and inclusive ranges `A-B`."""
    out = []
    for v in values:
        a, dash, b = v.partition("-")
        try:
            lo, hi = int(a), int(b) if dash else int(a)
        except ValueError:
            raise BadInput(f"--seeds: {v!r} is not an integer or a range A-B") from None
        if dash and hi < lo:
            raise BadInput(f"--seeds: empty range {v!r}")
        out.extend(str(s) for s in range(lo, hi + 1))
    return out


def axis_values(axis: str, raw: Iterable) -> list[str]:
    """An axis's values from flags or TOML (scalars or lists) as `stabilize` argument text."""
    items = [raw] if isinstance(raw, str | int | float) else list(raw)
    if any(isinstance(v, bool) or not isinstance(v, str | int | float) for v in items):
        raise BadInput(f"{axis}: values must be strings or numbers, got {items!r}")
    values = _split((str(v) for v in items), axis)
    return _seeds(values) if axis == "seeds" else values


def read_toml(path: Path) -> Axes:
    """Axes from a TOML file: one key per axis (a value or a list) and `args`, the fixed
    `stabilize` arguments of every cell."""
    text = read_option_file(path, "--grid")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"--grid {path}: not TOML ({exc})") from None
    unknown = sorted(set(data) - set(AXES) - {"args"})
    if unknown:
        raise BadInput(f"--grid {path}: unknown key(s) {', '.join(unknown)} "
                       f"(known: {', '.join(AXES)}, args)")
    axes = Axes()
    for axis in AXES:
        if axis in data:
            axes.values[axis] = axis_values(axis, data[axis])
    args = data.get("args", [])
    if not isinstance(args, list) or not all(isinstance(a, str) for a in args):
        raise BadInput(f"--grid {path}: args must be a list of strings")
    axes.extra = list(args)
    return axes


def _check_extra(extra: Sequence[str]) -> None:
    """The fixed arguments may not set an axis nor one of FORBIDDEN's options."""
    axis_opts = {o: a for a, o in AXIS_OPTIONS.items()} | {"--preview": "controllers",
                                                           "--mpc": "controllers"}
    for token in extra:
        name = token.split("=", 1)[0]
        if name in FORBIDDEN:
            raise BadInput(f"fixed argument {name}: not in a sweep ({FORBIDDEN[name]})")
        if name in axis_opts:
            raise BadInput(f"fixed argument {name}: is the {axis_opts[name]} axis; give it as "
                           f"a grid axis")


def expand(axes: Axes) -> list[Cell]:
    """Every cell of the grid (the product of the axes, each distinct argument list once),
    each checked by `stabilize`'s own parser and option checks."""
    _check_extra(axes.extra)
    v = axes.values

    def get(axis: str, default: str) -> list[str]:
        given = v.get(axis)
        if given is not None and not given:
            raise BadInput(f"the {axis} axis is empty")
        return given if given is not None else [default]

    sources = [("motion", m) for m in (v.get("motions") or [])] + \
              [("replay", r) for r in (v.get("replays") or [])]
    if not sources:
        sources = [("motion", _cli_default("motion"))]
    durations = get("durations", str(_cli_default("duration_s")))
    seeds = [int(s) for s in get("seeds", str(_cli_default("seed")))]
    product = itertools.product(get("predictors", _cli_default("predict_name")),
                                get("horizons", _cli_default("horizon")),
                                get("controllers", "ik"),
                                get("cameras", _cli_default("camera")),
                                seeds, sources, durations)
    cells = list({c.argv: c for c in (make_cell(*p, extra=axes.extra) for p in product)}
                 .values())
    for c in cells:
        check_cell(c)
    return cells


def _duration(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise BadInput(f"--durations: {text!r} is not a number") from None


def check_cell(cell: Cell) -> None:
    """BadInput (one line naming the cell) unless `stabilize` accepts the cell's arguments."""
    try:
        with cli.command.make_context("stabilize", [*cell.argv, "--json"]) as ctx:
            cli.check_combinations(ctx.params)
    except click.ClickException as exc:
        raise BadInput(f"cell `{cell.command}`: {exc.format_message()}") from None
    except BadInput as exc:
        raise BadInput(f"cell `{cell.command}`: {exc}") from None
