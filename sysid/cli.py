"""``sysid FILE.csv``: continuous-time model and delay of a step response (CLI wiring only).

Exit codes (`clikit.errors`): 0 ok; 2 bad input or usage (one line on stderr); 3 the
identification ran but its result failed its own checks (unstable, runaway, unconverged, poor
fit, delay on the bound); 130 interrupted.  ``--json`` prints exactly one JSON object on
stdout; warnings go to stderr.

The numerics (SRIVC, python-control, matplotlib) are imported inside ``command`` where they
run, so ``sysid --help`` loads none of them; the option defaults come from
`sysid.options`, their one home.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

import clikit
from clikit import POSITIVE_FLOAT, POSITIVE_INT, BadInput, FailedCheck, FiniteFloat
from sysid.io import MAX_ROWS, read_step_csv, to_rest
from sysid.model_file import Model, dynamics_from_dict
from sysid.options import DelaySearch, IdentifyOptions, ModelStructure

PROG = "sysid"
_STRUCTURE, _SEARCH, _OPTIONS = ModelStructure(), DelaySearch(), IdentifyOptions()
"""The defaults the options show and pass on."""


class DelayType(click.ParamType):
    """``auto`` (estimate), ``none`` (no delay) or a fixed delay in seconds >= 0."""

    name = "auto|none|SECONDS"

    def convert(self, value, param, ctx):
        if value is None or not isinstance(value, str):
            return value
        low = value.strip().lower()
        if low in ("auto", "none"):
            return "auto" if low == "auto" else None
        try:
            return FiniteFloat(min=0.0).convert(value, param, ctx)
        except click.BadParameter:
            self.fail(f"must be auto, none or seconds >= 0, not {value!r}", param, ctx)


def _load_dynamics(path: str):
    text = clikit.read_option_file(path, "--dynamics")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(f"--dynamics {path}: not JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        return dynamics_from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInput(f"--dynamics {path}: not a usable model file ({exc})") from None


def _poly(coeffs) -> str:
    """Descending coefficients as 's^3 + 27.11 s^2 + ...'."""
    n = len(coeffs) - 1
    terms = []
    for i, c in enumerate(coeffs):
        p = n - i
        if c == 0:
            continue
        mag = abs(c)
        num = "" if (mag == 1 and p > 0) else f"{mag:.6g}"
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        body = f"{num} {var}".strip() if num and var else (num or var)
        sign = "-" if c < 0 else "+"
        terms.append((sign, body))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


def _human(model: Model, name: str, n_samples: int) -> str:
    num, den = _poly(model.num), _poly(model.den)
    pre = f"e^(-{model.delay_s:.5g} s) " if model.delay_s > 0 else ""
    width = max(len(num), len(den))
    lead = "  P(s) = " + pre
    pad = " " * len(lead)
    si = model.step_info
    lines = [
        f"{name}: {n_samples} samples at {model.sample_rate_hz:.4g} Hz, "
        f"{len(model.den) - 1} poles, {len(model.num) - 1} zeros",
        "",
        pad + num.center(width),
        lead + "-" * width,
        pad + den.center(width),
        "",
    ]
    if model.delay_ci_s is not None:
        lo, hi = model.delay_ci_s
        lines.append(
            f"  tau_d = {1e3 * model.delay_s:.2f} ms   (95 % interval {1e3 * lo:.2f} .. "
            f"{1e3 * hi:.2f} ms, coloured-noise corrected"
            + ("; NOT identifiable)" if model.delay_warning else ")")
        )
    else:
        lines.append(f"  tau_d = {1e3 * model.delay_s:.2f} ms   (fixed)")
    how = (
        "dynamics held from --dynamics; gain and delay estimated"
        if model.parameter_names[:1] == ("gain",)
        else f"{model.iterations} SRIVC iterations, "
        f"{'converged' if model.converged else 'NOT converged'}"
    )
    if model.decimation > 1:
        how += f"; fitted on {model.decimation}-sample bins"
    lines += [
        f"  NRMSE fit = {model.fit_nrmse:.4f}   ({how})",
        f"  horizon k = ceil(tau_d / camera period) = {model.horizon_steps}   "
        f"(camera {model.camera_rate_hz:.4g} Hz)",
        "",
        "  step characteristics (delay-free model, Table 2)",
        f"    rise time (s)       {si.rise_time_s:.3f}",
        f"    settling time (s)   {si.settling_time_s:.3f}",
        f"    overshoot (%)       {si.overshoot_pct:.3f}",
        "    peak time (s)       "
        + ("none (no overshoot)" if si.peak_time_s is None else f"{si.peak_time_s:.3f}"),
        f"    bandwidth (Hz)      {si.bandwidth_hz:.3f}",
        f"    NRMSE fit           {model.fit_nrmse:.4f}",
        "",
        "  poles: " + ", ".join(f"{p:.4g}" for p in model.poles),
    ]
    if len(model.zeros):
        lines.append("  zeros: " + ", ".join(f"{z:.4g}" for z in model.zeros))
    return "\n".join(lines)


@click.command("sysid", context_settings=clikit.CONTEXT_SETTINGS,
               epilog=clikit.epilog(PROG))
@click.argument("file", metavar="FILE.csv")
@click.option("--poles", type=click.IntRange(1, 8), default=_STRUCTURE.n_poles,
              show_default=True, help="Number of poles n of A(s).")
@click.option("--zeros", type=click.IntRange(0, 7), default=_STRUCTURE.n_zeros,
              show_default=True, help="Number of zeros m of B(s) (m < n).")
@click.option("--delay", type=DelayType(), default="auto", show_default=True,
              help="Estimate the delay, assume none, or fix it.")
@click.option("--max-delay", type=POSITIVE_FLOAT, default=_SEARCH.max_delay_s, show_default=True,
              metavar="SECONDS", help="Upper bound of the delay search.")
@click.option("--camera-rate", type=POSITIVE_FLOAT, default=None, metavar="HZ",
              help="Camera rate for the horizon k (default: the data's own rate).")
@click.option("--dynamics", type=str, default=None, metavar="MODEL.json",
              help="Hold poles and zeros of an earlier fit; estimate only delay and gain.")
@clikit.json_option
@click.option("--plot", type=click.Path(path_type=Path), default=None, metavar="PNG",
              help="Write data, model, residuals.")
@click.option("--save", type=click.Path(path_type=Path), default=None, metavar="MODEL.json",
              help="Write the model file.")
@clikit.force_option
@click.option("--t-col", default="t", show_default=True, help="Name of the time column (s).")
@click.option("--u-col", default="u", show_default=True, help="Name of the command column.")
@click.option("--y-col", default="y", show_default=True, help="Name of the measured column.")
@click.option("--max-rows", type=POSITIVE_INT, default=MAX_ROWS, show_default=True,
              help="Refuse a FILE with more data rows (memory grows ~0.5 KB per row).")
@click.option("--min-fit", type=FiniteFloat(max=1.0), default=_OPTIONS.min_fit, show_default=True,
              help="Sanity limit on the NRMSE fit (exit 3 below it).")
def command(file, poles, zeros, delay, max_delay, camera_rate, dynamics, as_json, plot, save,
            force, t_col, u_col, y_col, max_rows, min_fit):
    """Identify e^(-tau_d s) B(s)/A(s) from a step response FILE.csv (columns t,u,y) by SRIVC.

    Prints the transfer function, tau_d with its 95 % interval, the NRMSE fit, the
    step characteristics of the delay-free model (paper Table 2) and the prediction
    horizon k = ceil(tau_d / camera period).
    """
    if zeros >= poles:
        raise BadInput(f"--zeros {zeros} must be smaller than --poles {poles}")
    save_path = clikit.check_output(save, force, "--save")
    plot_path = clikit.check_output(plot, force, "--plot")
    dyn = _load_dynamics(dynamics) if dynamics else None
    rec = read_step_csv(file, t_col, u_col, y_col, max_rows)
    rec, warning = to_rest(rec)
    if warning:
        click.echo(f"{PROG}: warning: {warning}", err=True)
    if delay == "auto" and max_delay >= rec.t[-1] - rec.t[0]:
        raise BadInput("--max-delay is not shorter than the record")
    if isinstance(delay, float) and delay >= rec.t[-1] - rec.t[0]:
        raise BadInput(f"--delay {delay:g} s is not shorter than the record "
                       f"({rec.t[-1] - rec.t[0]:g} s)")
    from sysid.delay import IdentificationFailed
    from sysid.identification import identify

    search = DelaySearch(max_delay_s=max_delay) if delay == "auto" else delay
    try:
        model = identify(rec.t, rec.u, rec.y, ModelStructure(poles, zeros), delay=search,
                         dynamics=dyn, camera_rate_hz=camera_rate,
                         options=IdentifyOptions(min_fit=min_fit))
    except IdentificationFailed as exc:
        raise FailedCheck(str(exc)) from None
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise FailedCheck(f"identification failed: {exc}") from None
    if model.delay_warning:
        click.echo(f"{PROG}: warning: {model.delay_warning}", err=True)
    if as_json:
        click.echo(json.dumps(model.to_dict()))
    else:
        click.echo(_human(model, Path(file).name, rec.t.size))
    if save_path is not None:
        clikit.write_atomic(save_path, model.to_json() + "\n")
        click.echo(f"{PROG}: model saved to {save_path}", err=True)
    if plot_path is not None:
        from sysid.plot import plot_fit
        from sysid.srivc import simulate

        y_hat, _ = simulate(model.num, model.den, rec.t, rec.u, model.delay_s)
        title = f"{Path(file).name}: fit {model.fit_nrmse:.4f}, tau_d {1e3 * model.delay_s:.2f} ms"
        plot_fit(plot_path, rec.t, rec.u, rec.y, y_hat, title)
        click.echo(f"{PROG}: plot written to {plot_path}", err=True)


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`sysid`): the exit code under the CLI contract (clikit)."""
    return clikit.run(command, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
