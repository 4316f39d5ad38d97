"""Plane calibration from one camera frame: AprilTags laid at known plane positions (m) ->
the pixel-to-plane homography that session.json stores (`plane_homography_px_to_m`).

Procedure: lay at least four tags of the tracker's family flat at the height the arm's tags
move in, measure their centres in the plane frame (x right, y forward, metres), capture one
frame, run `stabilize-calibrate FRAME --tag ID:X,Y ...`. With five or more tags the fit is
over-determined and its residual is checked; a bad residual exits 3 (`clikit.errors`).

`stabilize-calibrate --arm SESSION --save arm.json` calibrates the arm's build from a recorded
sweep instead (stabilizer.app.arm_calibrate_cli, stabilizer.arm.calibration).
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import cv2
import numpy as np

import clikit
from clikit import NON_NEGATIVE_INT, POSITIVE_FLOAT, BadInput, FailedCheck
from stabilizer.devices.camera_live import CameraError, CameraFrames
from stabilizer.session.meta import SessionError, SessionMeta
from stabilizer.vision.homography import apply_homography
from stabilizer.vision.tracker import TrackerConfigError, detect_tags, make_detector

MAX_RESIDUAL_M = 0.003
"""A calibration whose worst tag misses its measured position by more than 3 mm is refused."""


PROG = "stabilize-calibrate"


class CalibrationError(BadInput):
    """Too few known tags seen, or an unreadable frame (bad input) - one line."""


def fit_plane_homography(centres_px: np.ndarray, plane_xy_m: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """DLT homography H with plane ~ H [px, 1] (least squares over all points, no RANSAC so a
    mismeasured tag shows in the residuals); returns (H, residual per tag in m)."""
    if len(centres_px) < 4:
        raise CalibrationError(f"need at least 4 known tags in view, found {len(centres_px)}")
    h, _ = cv2.findHomography(np.asarray(centres_px, float), np.asarray(plane_xy_m, float), 0)
    if h is None:
        raise CalibrationError("tag centres are degenerate (collinear?); spread them out")
    residual = np.linalg.norm(apply_homography(h, centres_px) - plane_xy_m, axis=1)
    return h, residual


def default_camera_matrix(width: int, height: int) -> list[list[float]]:
    """Pinhole guess (f = width px, about 53 deg horizontal field) when no intrinsics are known;
    the homography does not use it."""
    return [[float(width), 0.0, (width - 1) / 2], [0.0, float(width), (height - 1) / 2],
            [0.0, 0.0, 1.0]]


def calibrate_image(image: np.ndarray, known_m: dict[int, tuple[float, float]],
                    family: str = "tag36h11") -> dict:
    """Detect the known tags in a grey image and fit the homography; a report dict."""
    found = {d.tag_id: d for d in detect_tags(make_detector(family), image)}
    ids = sorted(set(found) & set(known_m))
    missing = sorted(set(known_m) - set(found))
    px = np.array([found[i].centre_px for i in ids]).reshape(-1, 2)
    xy = np.array([known_m[i] for i in ids], float).reshape(-1, 2)
    h, residual = fit_plane_homography(px, xy)
    return {"homography": h, "ids": ids, "missing": missing, "residual_m": residual,
            "checked": len(ids) > 4}


def _parse_tag(text: str) -> tuple[int, tuple[float, float]]:
    try:
        tag, xy = text.split(":")
        x, y = (float(v) for v in xy.split(","))
        tag_id = int(tag)
    except ValueError:
        raise BadInput(f"--tag wants ID:X,Y (metres), got {text!r}") from None
    if tag_id < 0 or not (np.isfinite(x) and np.isfinite(y)):
        raise BadInput(f"--tag wants an id >= 0 and finite X,Y (metres), got {text!r}")
    return tag_id, (x, y)


def _first_frame(source: str) -> np.ndarray:
    path = Path(source)
    if path.is_file() and path.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".pgm"):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise CalibrationError(f"{path}: cannot read image")
        return image
    frames = CameraFrames(source, pace=False, max_frames=1).frames()
    frame = next(iter(frames), None)
    if frame is None:
        raise CalibrationError(f"{source}: no frame")
    return frame.image


@click.command(PROG, context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog(PROG))
@click.argument("source", required=False)
@click.option("--tag", "tags", multiple=True, metavar="ID:X,Y",
              help="A tag of known centre position in the plane (m); at least 4, 5+ checks.")
@click.option("--family", default="tag36h11", show_default=True)
@click.option("--base-id", type=NON_NEGATIVE_INT, default=0, show_default=True,
              help="Tag id on the wearer's base.")
@click.option("--ee-id", type=NON_NEGATIVE_INT, default=1, show_default=True,
              help="Tag id on the end effector.")
@click.option("--tag-size", "tag_size_m", type=POSITIVE_FLOAT, default=0.04, show_default=True,
              help="Black-square side of the arm's tags (m).")
@click.option("--rate", "rate_hz", type=POSITIVE_FLOAT, default=26.0, show_default=True,
              help="Nominal camera rate (Hz) written to the calibration.")
@click.option("--out", "out_path", type=click.Path(path_type=Path),
              help="Calibration JSON (session.json fields) for stabilize --calibration.")
@click.option("--arm", "arm_session", type=click.Path(path_type=Path), default=None,
              metavar="SESSION",
              help="Instead: calibrate the arm's build (horn, base tag, pinion, extension "
                   "zero) from a recorded sweep session (sim sweep, stabilize --arm-sweep); "
                   "see --save.")
@click.option("--save", "save_path", type=click.Path(path_type=Path), default=None,
              help="--arm: write the arm calibration (arm.json) for stabilize --arm-calibration.")
@click.option("--residual", type=click.Choice(["none", "forest"]), default="none",
              show_default=True,
              help="--arm: also fit a residual forest (sysid.kincal.residual_models).")
@click.option("--free", "free_params", multiple=True, metavar="NAME",
              help="--arm: also identify a parameter held by default (ee_tag_along_m, "
                   "ee_tag_lateral_m).")
@click.option("--draws", type=clikit.POSITIVE_INT, default=None,
              help="--arm: Monte Carlo draws of the end-effector uncertainty [default: 10000].")
@clikit.seed_option()
@clikit.force_option
@clikit.json_option
def command(source, tags, family, base_id, ee_id, tag_size_m, rate_hz, out_path, arm_session,
            save_path, residual, free_params, draws, seed, force, as_json):
    """Fit the plane homography from a frame (SOURCE: image, video file or camera index), or
    with --arm SESSION the arm's build from a recorded sweep."""
    if arm_session is not None:
        if source is not None or tags or out_path is not None:
            raise BadInput("--arm SESSION takes no SOURCE, --tag or --out (it writes --save)")
        from stabilizer.app.arm_calibrate_cli import calibrate_arm_command

        return calibrate_arm_command(arm_session, save_path, residual, free_params, draws,
                                     seed, force, as_json)
    if source is None or not tags or out_path is None:
        raise BadInput("give SOURCE, at least 4 --tag ID:X,Y and --out (or --arm SESSION)")
    if save_path is not None or residual != "none" or free_params or draws is not None:
        raise BadInput("--save, --residual, --free and --draws go with --arm SESSION")
    clikit.check_output(out_path, force, "--out")
    known = dict(_parse_tag(t) for t in tags)
    try:
        image = _first_frame(source)
        report = calibrate_image(image, known, family)
        h_img, w_img = image.shape[:2]
        meta = SessionMeta(frame_width=w_img, frame_height=h_img,
                           camera_matrix=default_camera_matrix(w_img, h_img),
                           tag_size_m=tag_size_m, base_tag_id=base_id, ee_tag_id=ee_id,
                           nominal_rate_hz=rate_hz, source="camera",
                           plane_homography_px_to_m=report["homography"].tolist(),
                           tag_family=family,
                           notes=f"calibrated from {source} with tags {report['ids']}").validate()
    except (CameraError, SessionError, TrackerConfigError) as exc:
        raise CalibrationError(str(exc)) from None
    worst = float(report["residual_m"].max())
    out = {"calibration": str(out_path), "tags_used": report["ids"],
           "tags_missing": report["missing"], "max_residual_mm": worst * 1e3,
           "checked": report["checked"]}
    if report["checked"] and worst > MAX_RESIDUAL_M:
        raise FailedCheck(f"worst tag misses its measured position by {worst * 1e3:.1f} "
                                 f"mm (> {MAX_RESIDUAL_M * 1e3:.0f} mm): re-measure the tags")
    clikit.write_atomic(out_path, meta.to_json())
    if not report["checked"]:
        click.echo(f"{PROG}: warning: only 4 tags, the fit is exact and unchecked; "
                   "use 5 or more", err=True)
    if as_json:
        click.echo(json.dumps(out))
    else:
        click.echo(f"wrote {out_path}: {len(report['ids'])} tags {report['ids']}, worst "
                   f"residual {worst * 1e3:.2f} mm" +
                   (f", not seen: {report['missing']}" if report["missing"] else ""))


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`stabilize-calibrate`): the exit code under the CLI contract."""
    return clikit.run(command, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
