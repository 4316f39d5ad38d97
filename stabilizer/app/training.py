"""What a run's predictor is fitted on and which part of the disturbance is scored: the
synthetic or recorded --motion (stabilizer.app.backends), a replayed session, --fit-on, or
FALLBACK_FIT when a recorded disturbance is too short to fit on, with the notes the user is
told about each.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from clikit import BadInput
from stabilizer.app.backends import (
    BackendError,
    BackendOptions,
    motion_scale,
    recorded_split,
    training_series,
)
from stabilizer.app.recorded import Replay, track
from stabilizer.app.runs import setup_errors
from stabilizer.session.mcap_import import is_mcap
from stabilizer.session.tag_track import fill_gaps


def replay_options(options: BackendOptions, replay: Replay, fit_s: float | None):
    """(training xy, training rate, run options, scored from): the replayed session drives
    the simulated arm at its own camera rate (its nominal rate); BackendError if too short."""
    options = replace(options, camera_rate_hz=replay.rate_hz)
    t = replay.tracked.t_s
    return recorded_split(options, t, fill_gaps(t, replay.tracked.base_xy_m), fit_s,
                          replay.name)


FALLBACK_FIT = "the simulator's AR(11) motion (paper Table 3)"
"""What a predictor is fitted on when the recorded disturbance is too short to fit on a
third of it: the motion model of the simulator's default disturbance (backends.
training_series of `ar11`), sampled at the run's camera rate."""


def _split(options: BackendOptions, fit_s: float | None, replay: Replay | None):
    if replay is not None:
        return replay_options(options, replay, fit_s)
    return training_series(options, fit_s)


@dataclass(frozen=True)
class FitNote:
    """What prepare() tells the user: what the predictor was fitted on (None: the
    disturbance itself) and one-line warnings, said once the runs have succeeded (a bad
    input later on stays a single line)."""

    fitted_on: str | None = None
    warnings: tuple[str, ...] = ()


def _split_or_fallback(options: BackendOptions, fit_s: float | None, default_fit: bool,
                       replay: Replay | None):
    """(training, rate, run options, scored from, FitNote): a recorded disturbance too short
    for the default fit (a third of it, default_fit) is run and scored whole, the predictor
    fitted on FALLBACK_FIT at its camera rate, and the note says so."""
    try:
        return (*_split(options, fit_s, replay), FitNote())
    except BackendError as exc:
        if not default_fit:
            raise
        _, _, run, score_from_s = _split(options, 0.0, replay)   # too short even to score
        training, rate, _, _ = training_series(replace(run, motion="ar11"), None)
        return training, rate, run, score_from_s, FitNote(FALLBACK_FIT, (
            f"{exc}; the predictor is fitted instead on {len(training)} samples of "
            f"{FALLBACK_FIT} at {rate:g} Hz and the whole run is scored",))


def cut_warning(requested_s: float, run: BackendOptions, score_from_s: float) -> str | None:
    """The warning when a recorded motion ends before --duration seconds are scored."""
    scored_s = run.duration_s - score_from_s
    if scored_s < requested_s - 1e-6:
        return (f"the motion ends after {run.duration_s:.2f} s: the run stops there "
                f"({scored_s:.2f} s scored), not after --duration {requested_s:g} s")
    return None


def fit_series(path: Path, scale, rate_hz: float) -> tuple[np.ndarray, float]:
    """Training data and its rate from a motion-only session (tracked from its video, at its
    nominal rate) or a motion file (sampled at rate_hz, the run's camera rate)."""
    from predict.motion import MotionError, motion_from_spec

    if Path(path).is_dir() or is_mcap(path):
        tracked, rate_hz = track(path)
        t, xy = tracked.t_s, fill_gaps(tracked.t_s, tracked.base_xy_m)
    else:
        try:
            m = motion_from_spec(str(path), 0.0, 0)
        except MotionError as exc:
            raise BadInput(str(exc)) from None
        t = np.arange(0, m.end_s, 1 / rate_hz)
        xy = np.array([m.position(ti) for ti in t])
    with setup_errors():
        recorded_split(BackendOptions(scale=scale, camera_rate_hz=rate_hz), t, xy, 0.0,
                       str(path))
    return (xy - xy[0]) * motion_scale(xy - xy[0], scale), rate_hz


def prepare(options: BackendOptions, needs_fit: bool, fit_s: float | None,
            fit_on: Path | None, replay: Replay | None):
    """(training xy, training rate, run options, scored from, FitNote) of an experiment:
    from the replayed session, the synthetic or recorded --motion (stabilizer.app.backends),
    --fit-on, or FALLBACK_FIT when the recorded disturbance is too short for the default
    fit; the note also warns when a recorded motion is shorter than --duration."""
    requested_s = options.duration_s
    default_fit = needs_fit and fit_s is None
    fit_s = fit_s if needs_fit else 0.0
    with setup_errors():
        training, rate, options, score_from_s, note = _split_or_fallback(
            options, fit_s, default_fit, replay)
    cut = None if options.motion_xy_m is None else cut_warning(requested_s, options,
                                                                score_from_s)
    if cut is not None:
        note = replace(note, warnings=(*note.warnings, cut))
    if fit_on is not None:
        training, rate = fit_series(fit_on, options.scale, options.camera_rate_hz)
        note = replace(note, fitted_on=str(fit_on))
    return training, rate, options, score_from_s, note
