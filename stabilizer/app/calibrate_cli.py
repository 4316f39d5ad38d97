"""`stabilize-calibrate`: the plane calibration from one camera frame. AprilTags laid at
known plane positions (m) give the pixel-to-plane homography that session.json stores
(`plane_homography_px_to_m`); the fit is stabilizer.vision.plane_fit's, this is its command.

Procedure: lay at least four tags of the tracker's family flat at the height the arm's tags
move in, measure their centres in the plane frame (x right, y forward, metres), capture one
frame, run `stabilize-calibrate FRAME --tag ID:X,Y ...`. With five or more tags the fit is
over-determined and its residual is checked; a bad residual exits 3 (`clikit.errors`).

`stabilize-calibrate --arm SESSION --save arm.json` calibrates the arm's build from a recorded
pose sweep instead (stabilizer.app.arm_calibrate_cli, stabilizer.arm.calibration).
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

import clikit
from clikit import NON_NEGATIVE_INT, POSITIVE_FLOAT, BadInput, FailedCheck
from predict.paper import PAPER_RATE_HZ
from stabilizer.vision.plane_fit import MIN_TAGS
from sysid.kincal.uncertainty import MC_DRAWS

MAX_RESIDUAL_M = 0.003
"""A calibration whose worst tag misses its measured position by more than 3 mm is refused."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm")
"""SOURCE files read as one still image (anything else: a camera index or a video file)."""

PROG = "stabilize-calibrate"


class CalibrationError(BadInput):
    """An unreadable frame or camera, or calibration metadata that does not validate (one
    line)."""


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
    import cv2

    from stabilizer.devices.camera_live import CameraFrames

    path = Path(source)
    if path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES:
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
              help=f"A tag of known centre position in the plane (m); at least {MIN_TAGS}, "
                   f"{MIN_TAGS + 1}+ checks.")
@click.option("--family", default="tag36h11", show_default=True)
@click.option("--base-id", type=NON_NEGATIVE_INT, default=0, show_default=True,
              help="Tag id on the wearer's base.")
@click.option("--ee-id", type=NON_NEGATIVE_INT, default=1, show_default=True,
              help="Tag id on the end effector.")
@click.option("--tag-size", "tag_size_m", type=POSITIVE_FLOAT, default=0.04, show_default=True,
              help="Black-square side of the arm's tags (m).")
@click.option("--rate", "rate_hz", type=POSITIVE_FLOAT, default=PAPER_RATE_HZ,
              show_default=True, help="Nominal camera rate (Hz) written to the calibration.")
@click.option("--out", "out_path", type=click.Path(path_type=Path),
              help="Calibration JSON (session.json fields) for stabilize --calibration.")
@click.option("--arm", "arm_session", type=click.Path(path_type=Path), default=None,
              metavar="SESSION",
              help="Instead: calibrate the arm's build (horn, base tag, pinion, extension "
                   "zero) from a recorded pose sweep (sim sweep, stabilize --arm-sweep); "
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
              help="--arm: Monte Carlo draws of the end-effector uncertainty "
                   f"[default: {MC_DRAWS}].")
@clikit.seed_option()
@clikit.force_option
@clikit.json_option
def command(source, tags, family, base_id, ee_id, tag_size_m, rate_hz, out_path, arm_session,
            save_path, residual, free_params, draws, seed, force, as_json):
    """Fit the plane homography from a frame (SOURCE: image, video file or camera index), or
    with --arm SESSION the arm's build from a recorded pose sweep."""
    if arm_session is not None:
        if source is not None or tags or out_path is not None:
            raise BadInput("--arm SESSION takes no SOURCE, --tag or --out (it writes --save)")
        from stabilizer.app.arm_calibrate_cli import calibrate_arm_command

        return calibrate_arm_command(arm_session, save_path, residual, free_params, draws,
                                     seed, force, as_json)
    if source is None or not tags or out_path is None:
        raise BadInput(f"give SOURCE, at least {MIN_TAGS} --tag ID:X,Y and --out (or --arm "
                       "SESSION)")
    if save_path is not None or residual != "none" or free_params or draws is not None:
        raise BadInput("--save, --residual, --free and --draws go with --arm SESSION")
    clikit.check_output(out_path, force, "--out")
    known = dict(_parse_tag(t) for t in tags)
    from stabilizer.devices.camera_live import CameraError
    from stabilizer.session.meta import SessionError, SessionMeta
    from stabilizer.vision.plane_fit import default_camera_matrix, fit_plane_from_image
    from stabilizer.vision.tracker import TrackerConfigError

    try:
        image = _first_frame(source)
        fit = fit_plane_from_image(image, known, family)
        h_img, w_img = image.shape[:2]
        meta = SessionMeta(frame_width=w_img, frame_height=h_img,
                           camera_matrix=default_camera_matrix(w_img, h_img),
                           tag_size_m=tag_size_m, base_tag_id=base_id, ee_tag_id=ee_id,
                           nominal_rate_hz=rate_hz, source="camera",
                           plane_homography_px_to_m=fit.homography.tolist(),
                           tag_family=family,
                           notes=f"calibrated from {source} with tags {fit.ids}").validate()
    except (CameraError, SessionError, TrackerConfigError) as exc:
        raise CalibrationError(str(exc)) from None
    _write_checked(fit, meta, out_path, as_json)


def _write_checked(fit, meta, out_path: Path, as_json: bool) -> None:
    """Refuse a checked fit whose worst tag misses by more than MAX_RESIDUAL_M, else write
    the calibration and say what it used."""
    worst = float(fit.residual_m.max())
    out = {"calibration": str(out_path), "tags_used": fit.ids, "tags_missing": fit.missing,
           "max_residual_mm": worst * 1e3, "checked": fit.checked}
    if fit.checked and worst > MAX_RESIDUAL_M:
        raise FailedCheck(f"worst tag misses its measured position by {worst * 1e3:.1f} "
                          f"mm (> {MAX_RESIDUAL_M * 1e3:.0f} mm): re-measure the tags")
    clikit.write_atomic(out_path, meta.to_json())
    if not fit.checked:
        click.echo(f"{PROG}: warning: only {MIN_TAGS} tags, the fit is exact and unchecked; "
                   f"use {MIN_TAGS + 1} or more", err=True)
    if as_json:
        click.echo(json.dumps(out))
    else:
        click.echo(f"wrote {out_path}: {len(fit.ids)} tags {fit.ids}, worst "
                   f"residual {worst * 1e3:.2f} mm" +
                   (f", not seen: {fit.missing}" if fit.missing else ""))


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`stabilize-calibrate`): the exit code under the CLI contract."""
    return clikit.run(command, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
