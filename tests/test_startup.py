"""Start in a blink: a console script's `--help` imports no heavy module. Each of the console
scripts of pyproject.toml [project.scripts] runs `main(["--help"])` in a fresh interpreter,
which then lists sys.modules; the heavy ones (numerics, vision, plotting, simulation, cluster,
file formats, servo SDK) belong inside the functions that need them. numpy and click are
cheap enough to import at the top. benchmarks/startup_bench.py times the same commands."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS: dict[str, str] = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
    "scripts"]
"""console script -> "module:function" (pyproject.toml [project.scripts])."""

HEAVY = ("scipy.signal", "scipy.optimize", "scipy.stats", "scipy.interpolate", "statsmodels",
         "control", "torch", "sklearn", "matplotlib", "cv2", "pupil_apriltags", "pymunk",
         "dask", "distributed", "mcap", "mcap_protobuf", "foxglove_schemas_protobuf",
         "filterpy", "dynamixel_sdk", "pandas")
"""Modules (and their submodules) that `--help` must not import."""

PROBE = """\
import contextlib, io, json, sys
from {module} import {function} as main


def helped(args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue()


code, text = helped(["--help"])
_, _, listed = text.partition("Commands:")
subcommands = [line.split()[0] for line in listed.split("\\n\\n")[0].splitlines()
               if line.startswith("  ") and line.split()]
codes = [helped([sub, "--help"])[0] for sub in subcommands]
print(text + "\\n" + json.dumps({{"code": code, "subcommands": subcommands, "codes": codes,
                                  "modules": sorted(sys.modules)}}))
"""
"""`X --help`, then `X SUB --help` for every subcommand a group lists, in one interpreter."""


def heavy_among(modules) -> list[str]:
    """The HEAVY entries present in a list of module names (a submodule counts as its
    package: scipy.signal._filters is scipy.signal)."""
    return [h for h in HEAVY if any(m == h or m.startswith(h + ".") for m in modules)]


def help_modules(script: str) -> tuple[int, str, list[str]]:
    """(exit code, help text, sorted sys.modules) of `script --help` and of every subcommand's
    `--help` in a fresh interpreter; every one must exit 0."""
    module, function = SCRIPTS[script].split(":")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run([sys.executable, "-c", PROBE.format(module=module, function=function)],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    text, _, last = proc.stdout.rstrip("\n").rpartition("\n")
    got = json.loads(last)
    assert all(c == 0 for c in got["codes"]), got
    assert ("Commands:" in text) == bool(got["subcommands"]), (text, got["subcommands"])
    return got["code"], text, got["modules"]


def test_the_nine_console_scripts():
    assert sorted(SCRIPTS) == sorted(["sysid", "predict", "sim", "stabilize",
                                      "stabilize-calibrate", "stabilize-sweep", "errmodel",
                                      "stabilize-export", "kincal"])


def test_heavy_among_counts_submodules_not_namesakes():
    assert heavy_among(["scipy", "scipy.linalg", "scipy.signal._filters", "controller",
                        "control", "cv2.data", "numpy", "click", "torchvision"]) == \
        ["scipy.signal", "control", "cv2"]


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_help_imports_no_heavy_module(script):
    code, text, modules = help_modules(script)
    assert code == 0 and "Usage:" in text, text
    assert "click" in modules and SCRIPTS[script].split(":")[0] in modules
    heavy = heavy_among(modules)
    assert not heavy, f"`{script} --help` imports {', '.join(heavy)}"
