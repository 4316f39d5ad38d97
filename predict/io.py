"""Reading motion recordings into plane metres at the camera rate: motion CSV (`t,x,y`, m),
OpenSim/Vicon `.trc` marker files (mm or m; Y is vertical so the overhead plane is X-Z),
recorded session directories with `truth.csv`; resampling, gap report and the bad-input
checks (`clikit.BadInput` carries the one-line message the CLI prints with exit code 2)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clikit import (
    MISSING_CELLS,
    ROWS_OPTION,
    BadInput,
    InputFileError,
    check_magnitude,
    check_seconds,
    read_columns,
    write_atomic,
)
from predict.ar import pieces
from predict.base import Predictor, load_predictor
from predict.stream import pause_frames

IRREGULAR_REL = 0.05  # timestamp spread (max-min of dt, relative to the median) that warns
# a time step longer than this many output frame periods is a dropout (missing samples that
# the predictors coast), not jitter to interpolate over: a tracker at 30 Hz that drops one
# frame leaves a 67 ms step, inside 2 periods of a 26 Hz camera; three dropped frames do not
MAX_GAP_FRAMES = 2.0
MAX_SAMPLES = 50_000
"""Default limit on the rows of a recording and on the samples after resampling
(`--max-rows`): 32 min at 26 Hz, ~1.2 GB peak. The time and memory of the ADF test and of
the order search grow faster than the length (the ADF's lag regression above all)."""
MAX_ABS_POSITION_M = 100.0
"""Largest |x| or |y| accepted as plane metres (a file in millimetres fails here)."""
MAX_STEP_S = 1.0
"""Longest median time step of a motion recording (a camera or mocap runs at >= 1 Hz)."""


@dataclass
class Motion:
    """A base-position series: times (s), plane positions (m, NaN = missing), provenance."""

    t_s: np.ndarray
    xy_m: np.ndarray
    source: str
    warnings: list[str] = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else 0.0


def _float(s: str) -> float:
    """A .trc cell: empty or nan-like = missing (NaN); ValueError unless a finite number."""
    s = s.strip()
    if s.lower() in MISSING_CELLS:
        return float("nan")
    v = float(s)
    if not np.isfinite(v):
        raise ValueError(s)
    return v


def read_motion_csv(path: Path, cols: tuple[str, str, str] = ("t", "x", "y"),
                    max_rows: int | None = MAX_SAMPLES) -> Motion:
    """Motion CSV: header row with `t,x,y` (metres), `#` comment lines; empty cell = missing."""
    table = read_columns(path, cols, allow_missing=True, min_rows=0, max_rows=max_rows)
    check_seconds(path, table[cols[0]], cols[0], MAX_STEP_S)
    for c in cols[1:]:
        check_magnitude(path, table[c], c, MAX_ABS_POSITION_M, "m")
    return Motion(table[cols[0]], np.column_stack([table[cols[1]], table[cols[2]]]),
                  str(path))


def read_trc(path: Path, marker: str) -> Motion:
    """OpenSim .trc marker file: marker's X and Z (overhead plane; Y is vertical) in metres."""
    try:
        lines = Path(path).read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as e:
        raise InputFileError(path, f"not a UTF-8 text file (byte {e.start})") from None
    except OSError as e:
        raise InputFileError(path, f"cannot read ({e.strerror or e})") from None
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise BadInput(f"{path}: not a .trc marker file (no PathFileType header)")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    meta = dict(zip(keys, vals, strict=False))
    units = meta.get("Units", "mm").strip().lower()
    scale = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}.get(units)
    if scale is None:
        raise BadInput(f"{path}: unknown units {units!r} (mm, cm or m)")
    names = [n.strip() for n in lines[3].split("\t")]
    markers = [n for n in names[2:] if n]
    if marker not in markers:
        raise BadInput(f"{path}: no marker {marker!r} (markers: {', '.join(markers)})")
    col = 2 + 3 * markers.index(marker)  # Frame#, Time, then X/Y/Z per marker
    rows = []
    for line in lines[4:]:
        f = line.split("\t")
        try:
            float(f[0])
        except (ValueError, IndexError):
            continue  # the X1/Y1/Z1 row and blank lines
        try:
            rows.append([_float(f[1]), *(_float(f[c]) if c < len(f) else np.nan
                                          for c in (col, col + 2))])
        except ValueError:
            raise BadInput(f"{path}: not a finite number in frame {f[0]}") from None
    if not rows:
        raise BadInput(f"{path}: no data rows")
    d = np.asarray(rows)
    check_seconds(path, d[:, 0], "Time", MAX_STEP_S)
    check_magnitude(path, d[:, 1:] * scale, marker, MAX_ABS_POSITION_M, "m")
    return Motion(d[:, 0], d[:, 1:] * scale, f"{path}:{marker}")


def read_motion(path: str | Path, marker: str | None = None,
                max_rows: int | None = MAX_SAMPLES) -> Motion:
    """Any supported recording: .trc (needs marker), session directory (truth.csv), CSV;
    at most max_rows rows."""
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "no such file or directory")
    if p.is_dir():
        truth = p / "truth.csv"
        if not truth.exists():
            raise BadInput(f"{p}: session directory without truth.csv "
                             "(camera sessions need the tracker: use `stabilize`)")
        m = read_motion_csv(truth, ("t", "base_x", "base_y"), max_rows)
    elif p.suffix.lower() == ".trc":
        if not marker:
            raise BadInput(f"{p}: a .trc file needs --marker NAME")
        m = read_trc(p, marker)
        if max_rows is not None and len(m.t_s) > max_rows:
            raise InputFileError(p, f"{len(m.t_s)} frames, more than the limit of {max_rows}; "
                                    f"raise it with {ROWS_OPTION} N or decimate the file")
    else:
        m = read_motion_csv(p, max_rows=max_rows)
    check_motion(m)
    return m


def resampled_count(m: Motion, rate_hz: float) -> float:
    """Number of samples `resample` gives at rate_hz, computed before allocating them (a
    float: infinite when span * rate overflows)."""
    # n = floor(span * rate) + 1
    return float(np.floor((m.t_s[-1] - m.t_s[0]) * rate_hz + 1e-9)) + 1.0


def check_resample(m: Motion, rate_hz: float, max_samples: int | None = MAX_SAMPLES) -> None:
    """BadInput when resampling m at rate_hz would give more than max_samples samples (or
    more than any machine could hold, whatever the limit)."""
    n = resampled_count(m, rate_hz)
    limit = np.iinfo(np.int64).max if max_samples is None else max_samples
    if not n <= limit:
        count = f"{int(n)}" if n < 1e15 else f"{n:.3g}"
        raise BadInput(f"{m.source}: {m.t_s[-1] - m.t_s[0]:g} s at {rate_hz:g} Hz is {count} "
                       f"samples, more than the limit of {limit}; raise it with "
                       f"{ROWS_OPTION} N, lower --rate, or cut the recording")


def check_motion(m: Motion) -> None:
    """Times finite and strictly increasing; each coordinate present and not constant."""
    if len(m.t_s) < 2:
        raise BadInput(f"{m.source}: {len(m.t_s)} sample(s); need a series")
    if not np.all(np.isfinite(m.t_s)):
        raise BadInput(f"{m.source}: missing or non-numeric time stamps")
    if np.any(np.diff(m.t_s) <= 0):
        i = int(np.flatnonzero(np.diff(m.t_s) <= 0)[0])
        raise BadInput(f"{m.source}: time stamps not increasing at sample {i + 1} "
                         f"({m.t_s[i]:g} then {m.t_s[i + 1]:g} s)")
    for j, ax in enumerate("xy"):
        v = m.xy_m[:, j][~np.isnan(m.xy_m[:, j])]
        if len(v) == 0:
            raise BadInput(f"{m.source}: coordinate {ax} has no values")
        if np.ptp(v) == 0:
            raise BadInput(f"{m.source}: coordinate {ax} is constant ({v[0]:g} m); "
                             "nothing to model")


def resample(m: Motion, rate_hz: float, max_gap: float = MAX_GAP_FRAMES) -> Motion:
    """Linear interpolation onto a uniform grid at rate_hz; never across NaN or a time step
    longer than max_gap frame periods (1 / rate_hz): those grid points are missing (NaN).

    Warns for irregular timestamps; a regular series already at rate_hz is kept as is.
    """
    dt = np.diff(m.t_s)
    med = float(np.median(dt))
    warnings = list(m.warnings)
    spread = float((dt.max() - dt.min()) / med)
    if spread > IRREGULAR_REL:
        warnings.append(f"irregular time stamps (steps {dt.min() * 1e3:.1f}-{dt.max() * 1e3:.1f} "
                        f"ms, median {med * 1e3:.1f} ms): resampled to {rate_hz:g} Hz")
    if spread <= IRREGULAR_REL and abs(1.0 / med - rate_hz) <= 0.005 * rate_hz:
        return Motion(m.t_s.copy(), m.xy_m.copy(), m.source, warnings)
    t = m.t_s[0] + np.arange(int(np.floor((m.t_s[-1] - m.t_s[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    i = np.clip(np.searchsorted(m.t_s, t, side="right") - 1, 0, len(m.t_s) - 2)
    t0, t1 = m.t_s[i], m.t_s[i + 1]
    w = ((t - t0) / (t1 - t0))[:, None]
    xy = (1 - w) * m.xy_m[i] + w * m.xy_m[i + 1]
    exact = np.isclose(w[:, 0], 0.0)
    xy[exact] = m.xy_m[i[exact]]  # on a source sample: no need for the next one
    gap = (t1 - t0) > max_gap / rate_hz
    xy[gap & ~exact] = np.nan
    return Motion(t, xy, m.source, warnings)


def gap_report(m: Motion) -> dict:
    """Missing samples (NaN rows): count, number of runs, longest run (frames and s), and the
    segments between pauses (runs of at least `stream.pause_frames`), which are fitted
    together but never coasted or interpolated across."""
    bad = np.isnan(m.xy_m).any(axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    runs = edges[1::2] - edges[::2]
    longest = int(runs.max()) if len(runs) else 0
    period = 1.0 / m.rate_hz if m.rate_hz else 0.0
    long_run = pause_frames(m.rate_hz) if m.rate_hz else len(bad) + 1
    return {"missing": int(bad.sum()), "gaps": int(len(runs)), "longest_frames": longest,
            "longest_s": longest * period, "pauses": int((runs >= long_run).sum()),
            "segments": len(pieces(~bad, long_run))}


def write_motion_csv(path: Path, t_s: np.ndarray, xy_m: np.ndarray, comment: str = "") -> None:
    """Motion CSV `t,x,y` (metres), written atomically; NaN written as an empty cell."""
    lines = [f"# {comment}\n"] if comment else []
    lines.append("t,x,y\n")
    for t, (x, y) in zip(t_s, xy_m, strict=True):
        lines.append(f"{t:.6f},{'' if np.isnan(x) else f'{x:.9g}'},"
                     f"{'' if np.isnan(y) else f'{y:.9g}'}\n")
    write_atomic(path, "".join(lines))


def read_predictor(path: str | Path) -> Predictor:
    """A fitted predictor from a `predict --save` file: the one reader of predictor files
    (`predict`, `stabilize --predictor`); BadInput (one line) if it is not one."""
    try:
        return load_predictor(json.loads(Path(path).read_text()))
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as e:
        raise BadInput(f"{path}: not a usable predictor file ({e})") from None
