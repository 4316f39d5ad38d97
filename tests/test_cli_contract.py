"""The CLI contract over every console script (clikit; docs/design.md): a bad option value
is one line on stderr and exit 2, -h works everywhere, the shared options have one help text,
and an interrupt (SIGINT or SIGTERM) is one line and exit 130 with nothing left behind."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import click
import pytest

import clikit
from clikit import options as shared

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]


def _commands() -> dict[str, click.Command]:
    from predict.cli import cli as predict
    from sim.cli import cli as sim
    from stabilizer.app.calibrate_cli import command as calibrate
    from stabilizer.app.errmodel_cli import cli as errmodel
    from stabilizer.app.export_cli import command as export
    from stabilizer.app.stabilize_cli import command as stabilize
    from stabilizer.sweep.cli import command as sweep
    from sysid.cli import command as sysid
    from sysid.kincal.cli import cli as kincal

    return {"sysid": sysid, "predict": predict, "sim": sim, "stabilize": stabilize,
            "stabilize-calibrate": calibrate, "stabilize-export": export, "kincal": kincal,
            "errmodel": errmodel, "stabilize-sweep": sweep}


def _walk(name: str, cmd: click.Command, help_names=("--help",)):
    """(path, command, its help option names) of a command and, for a group, of every
    subcommand (which inherits the group's context settings)."""
    help_names = cmd.context_settings.get("help_option_names", help_names)
    yield name, cmd, tuple(help_names)
    if isinstance(cmd, click.Group):
        for sub, c in cmd.commands.items():
            yield from _walk(f"{name} {sub}", c, help_names)


ALL = [walked for name, top in _commands().items() for walked in _walk(name, top)]


def _script(name: str) -> str:
    path = BIN / name
    if not path.exists():
        pytest.skip(f"console script {name} not installed (pip install -e .)")
    return str(path)


def _run(cmdline: list[str], cwd: Path) -> subprocess.CompletedProcess:
    exe, *args = cmdline
    return subprocess.run([_script(exe), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


BAD_VALUES = [
    ["sysid", "x.csv", "--max-delay", "nan"],
    ["sysid", "x.csv", "--camera-rate", "-26"],
    ["sysid", "x.csv", "--poles", "abc"],
    ["predict", "x.csv", "--rate", "inf"],
    ["predict", "x.csv", "--order", "-1"],
    ["predict", "x.csv", "--split", "1.5"],
    ["sim", "step", "--joint", "pan", "-o", "s.csv", "--duration", "nan"],
    ["sim", "step", "--joint", "pan", "-o", "s.csv", "--duration", "1e9"],
    ["sim", "record", "-o", "sess", "--seed", "-1"],
    ["sim", "record", "-o", "sess", "--noise", "nan"],
    ["sim", "emulate", "--link", "dxl", "--ids", "1,x"],
    ["sim", "emulate", "--link", "dxl", "--duration", "-1"],
    ["stabilize", "--duration", "abc"],
    ["stabilize", "--camera", "fisheye"],
    ["stabilize", "--seed", "-1"],
    ["stabilize", "--duration", "nan"],
    ["stabilize-calibrate", "f.png", "--out", "c.json", "--tag", "1:0,0", "--base-id", "-1"],
    ["stabilize-calibrate", "f.png", "--out", "c.json", "--tag", "1:0,0", "--rate", "nan"],
    ["errmodel", "train", "s", "--epochs", "0"],
    ["errmodel", "nist", "x.csv", "--seed", "-1"],
    ["errmodel", "train", "s", "--model", "lstm"],
]


@pytest.mark.parametrize("cmdline", BAD_VALUES, ids=" ".join)
def test_bad_option_value_is_one_line_exit_2(cmdline, tmp_path):
    proc = _run(cmdline, tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{cmdline[0]}: error: "), proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("cmdline", [["sysid", "-h"], ["predict", "-h"], ["sim", "-h"],
                                     ["sim", "step", "-h"], ["sim", "emulate", "-h"],
                                     ["stabilize", "-h"], ["stabilize-calibrate", "-h"],
                                     ["errmodel", "-h"], ["errmodel", "train", "-h"]],
                         ids=" ".join)
def test_dash_h_is_help(cmdline, tmp_path):
    proc = _run(cmdline, tmp_path)
    assert proc.returncode == 0 and proc.stderr == "" and "Usage:" in proc.stdout


SHARED = {"--json": shared.JSON_HELP, "--force": shared.FORCE_HELP,
          "--seed": shared.SEED_HELP, "--duration": shared.DURATION_HELP}


@pytest.mark.parametrize("path, cmd, help_names", ALL, ids=[walked[0] for walked in ALL])
def test_shared_options_have_one_help_text_and_h(path, cmd, help_names):
    """Every --json/--force/--seed/--duration is clikit's, -h is help, exit codes are listed."""
    assert "-h" in help_names, path
    assert cmd.epilog == clikit.epilog(path), path  # exit codes, then the other commands
    assert cmd.epilog.startswith(clikit.EXIT_CODES_HELP), path
    for param in cmd.params:
        for flag in set(param.opts) & SHARED.keys():
            assert param.help == SHARED[flag], (path, flag, param.help)


def test_shared_options_are_used():
    """The shared options are present where expected (the test above is not vacuous)."""
    seen = {flag for path, cmd, _ in ALL for p in cmd.params for flag in p.opts if flag in SHARED}
    assert seen == SHARED.keys()


def _interrupt(cmdline, running: Path, sig, cwd: Path) -> subprocess.CompletedProcess:
    """Start cmdline, wait until its hidden temporary session directory beside `running`
    exists (the command is past start-up and working), then send sig."""
    exe, *args = cmdline
    proc = subprocess.Popen([_script(exe), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)
    deadline = time.monotonic() + 120
    while (time.monotonic() < deadline and proc.poll() is None
           and not any(running.parent.glob(f".{running.name}.*"))):
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    time.sleep(0.5)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_sim_record_is_one_line_130_nothing_left(sig, tmp_path):
    out = tmp_path / "sess"
    proc = _interrupt(["sim", "record", "-o", str(out), "--duration", "60"], out, sig, tmp_path)
    assert (proc.returncode, proc.stderr, proc.stdout) == (130, "sim: interrupted\n", "")
    assert list(tmp_path.iterdir()) == []  # no session, no temporary directory


def test_interrupted_stabilize_is_one_line_130(tmp_path):
    rec = tmp_path / "rec"
    proc = _interrupt(["stabilize", "--duration", "20", "--record", str(rec)], rec,
                      signal.SIGINT, tmp_path)
    assert (proc.returncode, proc.stderr.splitlines()) == (130, ["stabilize: interrupted"])
    assert list(tmp_path.iterdir()) == []


def test_every_console_script_is_covered_and_named_in_help():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    import clikit

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == set(clikit.COMMANDS) == set(_commands())
