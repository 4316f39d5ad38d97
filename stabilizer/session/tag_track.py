"""The tags tracked through a recorded session's video: the base and end-effector plane
positions per frame (two threads, one Detector each, the tracker configured from
session.json), giving the recorded base motion for a counterfactual replay
(`stabilize --replay`) and the recorded end-effector error for `--evaluate`."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from stabilizer.interfaces import Frame, Observation, TrackedSession
from stabilizer.session.reader import Session
from stabilizer.vision.tracker import AprilTagTracker, HomographyPlane


class ReplayError(ValueError):
    """The session's video does not show the tags session.json names."""


def tracker_for_session(session: Session) -> AprilTagTracker:
    """AprilTag tracker configured from session.json (family, ids, plane homography)."""
    m = session.meta
    return AprilTagTracker(HomographyPlane(m.homography()), m.base_tag_id, m.ee_tag_id,
                           family=m.tag_family)


def observe_all(frames: Iterable[Frame], tracker, threads: int = 2,
                progress: Callable[[], None] | None = None) -> list[Observation]:
    """tracker.observe over frames on `threads` threads, in order, a bounded number in flight."""
    out: list[Observation] = []
    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque = deque()
        for frame in frames:
            pending.append(pool.submit(tracker.observe, frame))
            while len(pending) > 4 * threads:
                out.append(pending.popleft().result())
                if progress:
                    progress()
        while pending:
            out.append(pending.popleft().result())
            if progress:
                progress()
    return out


def track_session(session: Session, threads: int = 2,
                  progress: Callable[[], None] | None = None) -> TrackedSession:
    """Track every frame of the session; ReplayError if the named tags never appear."""
    tracker = tracker_for_session(session)
    obs = observe_all(session.frames(), tracker, threads, progress)
    if not obs:
        raise ReplayError(f"{session.video_path}: no frames")
    nan = np.full(2, np.nan)
    base = np.array([nan if o.base_xy_m is None else o.base_xy_m for o in obs])
    ee = np.array([nan if o.ee_xy_m is None else o.ee_xy_m for o in obs])
    seen = frozenset(i for o in obs for i in o.seen_ids)
    for what, tag_id, xy in (("base", tracker.base_id, base), ("end-effector", tracker.ee_id, ee)):
        if np.all(np.isnan(xy[:, 0])):
            ids = ", ".join(map(str, sorted(seen))) or "none"
            raise ReplayError(f"{session.video_path}: {what} tag id {tag_id} from session.json "
                              f"never seen (tag ids seen: {ids})")
    return TrackedSession(np.array([o.t_s for o in obs]), base, ee, seen)


def track_frames(session: Session, keep: np.ndarray) -> TrackedSession:
    """Track only the frames where `keep` is true (the rest stay NaN): e.g. the still poses of
    a calibration sweep, whose moves are most of its video."""
    obs = observe_all((f for f in session.frames() if keep[f.index]), tracker_for_session(session))
    base = np.full((len(keep), 2), np.nan)
    ee = np.full((len(keep), 2), np.nan)
    for k, o in zip(np.flatnonzero(keep), obs):
        if o.base_xy_m is not None:
            base[k] = o.base_xy_m
        if o.ee_xy_m is not None:
            ee[k] = o.ee_xy_m
    return TrackedSession(np.asarray(session.frame_t_s, float), base, ee,
                          frozenset(i for o in obs for i in o.seen_ids))


def fill_gaps(t_s: np.ndarray, xy_m: np.ndarray) -> np.ndarray:
    """Linear interpolation over frames where a tag was not seen (ends held)."""
    ok = np.all(np.isfinite(xy_m), axis=1)
    return np.column_stack([np.interp(t_s, t_s[ok], xy_m[ok, j]) for j in range(2)])


def recorded_errors(tracked: TrackedSession) -> np.ndarray:
    """The session's own end-effector error (m): position minus its first seen position."""
    first = tracked.ee_xy_m[np.all(np.isfinite(tracked.ee_xy_m), axis=1)][0]
    return tracked.ee_xy_m - first
