"""The results of a grid of runs: a tidy CSV table, one row per finished cell (its grid
coordinates and every key of its `stabilize --json` object), appended and fsynced as each
cell finishes so that an interrupted grid loses no finished cell and resumes from the table;
the summary (best configuration per source, spread over seeds) and its plot.

Values: strings as they are, everything else as JSON text (numbers at full precision, so a
row reads back equal to the cell's JSON object; lists such as a per-joint horizon as
`[4, 6]`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clikit import BadInput
from stabilizer.sweep.cell import CellOutcome
from stabilizer.sweep.grid import Cell

CELL_COLUMNS = ("cell_key", "argv", "source", "config", "seed", "controller", "camera",
                "requested_horizon", "requested_duration_s")
"""The grid coordinates of a row (before the `stabilize --json` keys)."""
RUN_COLUMNS = ("worker", "cell_wall_s")
"""Where and how long the cell ran (after the `stabilize --json` keys)."""
TEXT_COLUMNS = frozenset({"cell_key", "argv", "source", "config", "controller", "camera",
                          "requested_horizon", "worker", "predict"})
"""Columns read back as text whatever they hold (a motion file named `1` stays a string)."""
SCORE_KEYS = ("mean_abs_dx_cm", "mean_abs_dy_cm")
"""The summary ranks configurations by the sum of these (mean over seeds)."""


def encode(value) -> str:
    """A table cell: a string as it is, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def decode(text: str, column: str = ""):
    """The value of a table cell (encode's inverse for the values `stabilize --json` holds)."""
    if column in TEXT_COLUMNS:
        return text
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def cell_values(cell: Cell) -> list:
    return [cell.key, cell.command, cell.source, cell.config, cell.seed, cell.controller,
            cell.camera, cell.horizon, cell.duration_s]


class ResultsTable:
    """The CSV file of a grid of runs: read (to resume), then appended to, one row per cell."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = Path(path)
        self.header: list[str] | None = None
        self.rows: dict[str, dict] = {}
        if resume and self.path.exists():
            self._read()
        elif self.path.exists():
            self.path.unlink()  # --force, checked by the caller

    def _read(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):  # a row cut by a crash: that cell runs again
            data = data[:data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as fh:
                fh.truncate(len(data))
        try:
            reader = csv.reader(io.StringIO(data.decode("utf-8")))
            header = next(reader, None)
            rows = list(reader)
        except (UnicodeDecodeError, csv.Error) as exc:
            raise BadInput(f"--resume {self.path}: not a sweep table ({exc})") from None
        if header is None:
            return
        if header[:len(CELL_COLUMNS)] != list(CELL_COLUMNS):
            raise BadInput(f"--resume {self.path}: not a sweep table (its header starts "
                           f"{','.join(header[:3])})")
        self.header = header
        for line, row in enumerate(rows, 2):
            if len(row) != len(header):
                raise BadInput(f"--resume {self.path}:{line}: {len(row)} fields, header has "
                               f"{len(header)}")
            self.rows.setdefault(row[0], {h: decode(v, h) for h, v in zip(header, row)})

    def done(self, cell: Cell) -> bool:
        return cell.key in self.rows

    def append(self, cell: Cell, outcome: CellOutcome) -> dict:
        """Write the cell's row (the header first, from its JSON keys) and fsync it."""
        keys = list(outcome.result)
        header = [*CELL_COLUMNS, *keys, *RUN_COLUMNS]
        new = self.header is None
        if new:
            self.header = header
        elif header != self.header:
            raise BadInput(f"{self.path}: cell `{cell.command}` gives the keys "
                           f"{','.join(keys)}, the table has other columns (a table of "
                           f"another version: write a new one)")
        values = [*cell_values(cell), *outcome.result.values(), outcome.worker,
                  round(outcome.wall_s, 6)]
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        if new:
            writer.writerow(header)
        writer.writerow([encode(v) for v in values])
        with open(self.path, "a", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        row = {h: decode(encode(v), h) for h, v in zip(header, values)}
        self.rows[cell.key] = row
        return row


@dataclass(frozen=True)
class ConfigSummary:
    """One configuration on one source: its metrics' mean and std over seeds."""

    source: str
    config: str
    seeds: int
    mean: dict[str, float]
    std: dict[str, float]

    @property
    def score(self) -> float:
        return sum(self.mean[k] for k in SCORE_KEYS)


def summarise(rows: Iterable[dict]) -> dict[str, list[ConfigSummary]]:
    """Per source, every configuration ranked by the mean over seeds of |dx| + |dy| (cm),
    best first; std is over seeds (ddof 0; 0 for one seed)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((str(r["source"]), str(r["config"])), []).append(r)
    out: dict[str, list[ConfigSummary]] = {}
    for (source, config), rs in groups.items():
        mean = {k: float(np.mean([r[k] for r in rs])) for k in SCORE_KEYS}
        std = {k: float(np.std([r[k] for r in rs])) for k in SCORE_KEYS}
        out.setdefault(source, []).append(ConfigSummary(source, config, len(rs), mean, std))
    for source in out:
        out[source].sort(key=lambda s: (s.score if math.isfinite(s.score) else math.inf,
                                        s.config))
    return out


def summary_text(summary: dict[str, list[ConfigSummary]], top: int = 10) -> str:
    """Per source the ranked configurations (at most top), the best marked."""
    lines = []
    for source, configs in summary.items():
        w = max(len("configuration"), *(len(s.config) for s in configs[:top])) + 2
        lines.append(f"{source}: {len(configs)} configuration(s), ranked by mean |dx| + |dy| "
                     f"over seeds (+/- std over seeds)")
        lines.append(f"  {'configuration':<{w}}{'seeds':>5}{'|dx| (cm)':>18}{'|dy| (cm)':>18}")
        for i, s in enumerate(configs[:top]):
            dx, dy = (f"{s.mean[k]:.3f} +/- {s.std[k]:.3f}" for k in SCORE_KEYS)
            lines.append(f"{'*' if i == 0 else ' '} {s.config:<{w}}{s.seeds:>5}{dx:>18}{dy:>18}")
    return "\n".join(lines)


def summary_json(summary: dict[str, list[ConfigSummary]]) -> dict:
    """The summary as JSON: per source, best first."""
    return {source: [{"config": s.config, "seeds": s.seeds, **{f"{k}": s.mean[k] for k in
                      SCORE_KEYS}, **{f"{k}_std_over_seeds": s.std[k] for k in SCORE_KEYS}}
                     for s in configs] for source, configs in summary.items()}


def plot_summary(summary: dict[str, list[ConfigSummary]], path: Path, title: str,
                 top: int = 12) -> None:
    """PNG: per source, the best configurations' mean |dx| and |dy| with the spread over
    seeds as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clikit import save_png

    sources = list(summary)
    fig, axes = plt.subplots(len(sources), 1, squeeze=False,
                             figsize=(10, 1.2 + 0.45 * sum(min(top, len(summary[s]))
                                                           for s in sources)))
    for ax, source in zip(axes[:, 0], sources):
        configs = summary[source][:top][::-1]
        y = np.arange(len(configs))
        for j, (k, label) in enumerate(zip(SCORE_KEYS, ("|dx|", "|dy|"))):
            ax.barh(y + (j - 0.5) * 0.38, [s.mean[k] for s in configs], height=0.38,
                    xerr=[s.std[k] for s in configs], label=label, capsize=2)
        ax.set_yticks(y, [s.config for s in configs], fontsize=7)
        ax.set_xlabel("mean error over seeds (cm); bars: +/- std over seeds")
        ax.set_title(source, fontsize=9)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=120)
    plt.close(fig)


def rows_of(table: ResultsTable, cells: Sequence[Cell]) -> list[dict]:
    """The table's rows of these cells, in grid order."""
    return [table.rows[c.key] for c in cells if c.key in table.rows]
