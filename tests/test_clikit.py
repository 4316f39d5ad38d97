"""The shared CLI layer: exit codes and one-line messages of the runner, the validating
types, the output-path checks, the atomic writer and the CSV column reader."""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import click
import numpy as np
import pytest

import clikit
from clikit import (
    BadInput,
    FailedCheck,
    FiniteFloat,
    InputFileError,
    IntList,
    atomic_path,
    check_output,
    read_columns,
    write_atomic,
)


def _command(action):
    @click.command(context_settings=clikit.CONTEXT_SETTINGS)
    @click.option("--rate", type=FiniteFloat(min=0.0, max=1000.0, min_open=True), default=1.0)
    @click.option("--ids", type=IntList(min=0, max=252), default="1,2")
    @clikit.seed_option()
    @clikit.duration_option(3.0)
    @clikit.json_option
    @clikit.force_option
    def cmd(rate, ids, seed, duration_s, as_json, force):
        """A test command."""
        click.echo(f"{rate} {ids} {seed} {duration_s}")
        return action()

    return cmd


def run(capsys, action, *args, known=()):
    code = clikit.run(_command(action), list(args), "prog", known=known)
    out = capsys.readouterr()
    return code, out.out, out.err


def _raise(exc):
    def action():
        raise exc
    return action


def test_valid_run_prints_and_returns_the_callbacks_code(capsys):
    assert run(capsys, lambda: None, "--rate", "2.5", "--ids", "3,4") == (
        0, "2.5 [3, 4] 0 3.0\n", "")
    assert run(capsys, lambda: 3)[0] == 3
    assert run(capsys, lambda: True)[0] == 0  # a bool is not an exit code


@pytest.mark.parametrize("args, fragment", [
    (["--rate", "nan"], "'--rate': 'nan' is not a finite number"),
    (["--rate", "inf"], "'--rate': 'inf' is not a finite number"),
    (["--rate", "0"], "'--rate': 0.0 is not in the range 0.0<x<=1000.0"),
    (["--rate", "abc"], "'--rate': 'abc' is not a valid float"),
    (["--seed", "-1"], "'--seed': -1 is not in the range x>=0"),
    (["--duration", "-2"], "'--duration': -2.0 is not in the range x>0.0"),
    (["--duration", "nan"], "'--duration': 'nan' is not a finite number"),
    (["--ids", "1,x"], "'--ids': '1,x' is not a comma-separated list of integers"),
    (["--ids", "1,300"], "'--ids': 300 is not in the range 0 <= x <= 252"),
    (["--nope"], "No such option '--nope'"),
])
def test_bad_option_value_is_one_line_and_exit_2(capsys, args, fragment):
    code, out, err = run(capsys, lambda: None, *args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("prog: error: ") and fragment in err, err


def test_error_types_map_to_their_codes_and_labels(capsys):
    assert run(capsys, _raise(BadInput("bad\nthing"))) == (2, "1.0 [1, 2] 0 3.0\n",
                                                           "prog: error: bad thing\n")
    assert run(capsys, _raise(FailedCheck("unstable")))[::2] == (3, "prog: failed: unstable\n")
    assert run(capsys, _raise(KeyError("k")))[::2] == (1, "prog: internal error: KeyError: 'k'\n")
    assert run(capsys, _raise(KeyboardInterrupt()))[::2] == (130, "prog: interrupted\n")
    assert run(capsys, _raise(click.exceptions.Abort()))[::2] == (130, "prog: interrupted\n")

    class BusFault(Exception):
        pass

    known = ((BusFault, "stopped, torque off", 3),)
    assert run(capsys, _raise(BusFault("port gone")), known=known)[::2] == (
        3, "prog: stopped, torque off: port gone\n")


def test_input_file_error_names_file_and_line():
    e = InputFileError("a.csv", "column t: empty", 7)
    assert str(e) == "a.csv:7: column t: empty" and isinstance(e, BadInput)
    assert str(InputFileError("a.csv", "no such file")) == "a.csv: no such file"


def test_help_with_h_and_shared_help_texts(capsys):
    code, out, err = run(capsys, lambda: None, "-h")
    assert code == 0 and err == "" and "--seed" in out and "A test command." in out
    opts = {p.name: p.help for p in _command(lambda: None).params}
    assert opts["seed"] == clikit.options.SEED_HELP
    assert opts["as_json"] == clikit.options.JSON_HELP
    assert opts["force"] == clikit.options.FORCE_HELP
    assert opts["duration_s"] == clikit.options.DURATION_HELP


def test_bare_group_is_one_line(capsys):
    @click.group()
    def grp():
        pass

    @grp.command()
    def sub():
        pass

    assert clikit.run(grp, [], "grp") == 2
    assert capsys.readouterr().err == "grp: error: missing command (see grp --help)\n"


def test_sigterm_interrupts_and_cleanup_runs(tmp_path):
    started, cleaned = tmp_path / "started", tmp_path / "cleaned"
    script = textwrap.dedent(f"""
        import time, pathlib, click, clikit
        @click.command()
        def cmd():
            try:
                pathlib.Path({str(started)!r}).touch()
                time.sleep(30)
            finally:
                pathlib.Path({str(cleaned)!r}).touch()
        raise SystemExit(clikit.run(cmd, [], "prog"))
    """)
    for sig in (signal.SIGTERM, signal.SIGINT):
        started.unlink(missing_ok=True)
        proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 30
        while not started.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 130 and err == "prog: interrupted\n", (sig, err)
        assert cleaned.exists()
        cleaned.unlink()


def test_sigterm_handler_is_restored(capsys):
    before = signal.getsignal(signal.SIGTERM)
    run(capsys, lambda: None)
    assert signal.getsignal(signal.SIGTERM) == before


# ---------------------------------------------------------------- output paths

def test_check_output(tmp_path):
    f = tmp_path / "out.json"
    assert check_output(None, False, "--save") is None
    assert check_output(f, False, "--save") == f
    f.write_text("x")
    with pytest.raises(BadInput, match=r"^--save .*out.json: exists; use --force"):
        check_output(f, False, "--save")
    assert check_output(str(f), True, "--save") == f
    with pytest.raises(BadInput, match="is a directory, expected a file"):
        check_output(tmp_path, True, "--save")
    with pytest.raises(BadInput, match="nodir does not exist"):
        check_output(tmp_path / "nodir" / "p.json", False, "--save")
    with pytest.raises(BadInput, match="out.json is not a directory"):
        check_output(f / "p.json", False, "--plot")


def test_check_output_directory(tmp_path):
    (tmp_path / "file").write_text("thesis")
    with pytest.raises(BadInput, match="is a file, expected a directory"):
        check_output(tmp_path / "file", True, "-o", directory=True)
    (tmp_path / "sess").mkdir()
    with pytest.raises(BadInput, match="exists; use --force"):
        check_output(tmp_path / "sess", False, "-o", directory=True)
    assert check_output(tmp_path / "sess", True, "-o", directory=True) == tmp_path / "sess"
    assert check_output(tmp_path / "new", False, "-o", directory=True) == tmp_path / "new"
    assert (tmp_path / "file").read_text() == "thesis"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_check_output_read_only_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(BadInput, match="is not writable"):
            check_output(ro / "x.json", False, "--save")
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_write_atomic_content_and_umask_mode(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "a.txt", "héllo\n")
        write_atomic(tmp_path / "b.bin", b"\x00\x01")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "héllo\n"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "t.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.txt"]
    (tmp_path / "d").mkdir()
    with pytest.raises(BadInput, match="is a directory"):
        write_atomic(tmp_path / "d", "x")  # a directory where a file is expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "t.txt"]


# ---------------------------------------------------------------- CSV columns

def _csv(tmp_path, text, name="f.csv", bom=False):
    p = tmp_path / name
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return p


def test_read_columns_named_comments_bom(tmp_path):
    p = _csv(tmp_path, "# a comment\n\nt, u ,y,label\n0,1,2,a\n# mid\n0.5,1e-3,-2,b\n", bom=True)
    tab = read_columns(p, ("t", "y"), min_rows=2)
    assert tab.header == ("t", "u", "y", "label")
    assert list(tab.columns) == ["t", "y"]
    np.testing.assert_array_equal(tab["t"], [0.0, 0.5])
    np.testing.assert_array_equal(tab["y"], [2.0, -2.0])
    np.testing.assert_array_equal(tab.lines, [4, 6])
    assert len(tab) == 2


@pytest.mark.parametrize("text, message", [
    ("", "f.csv: empty file (expected a header row t,x)"),
    ("# only\n", "f.csv: empty file (expected a header row t,x)"),
    ("1,2\n3,4\n", "f.csv:1: no header row (this line holds numbers; expected t,x)"),
    ("t,y\n1,2\n", "f.csv: missing column(s) x (header has: t, y)"),
    ("t,x\n1,2\n3\n", "f.csv:3: 1 fields, header has 2"),
    ("t,x\n1,2\n3,nan\n", "f.csv:3: column x is nan (not finite)"),
    ("t,x\n1,-inf\n", "f.csv:2: column x is -inf (not finite)"),
    ("t,x\n1,abc\n", "f.csv:2: column x: not a number: 'abc'"),
    ("t,x\n1,\n", "f.csv:2: column x: empty"),
    ("t,x\n", "f.csv: 0 data rows; need at least 1"),
])
def test_read_columns_errors(tmp_path, text, message):
    p = _csv(tmp_path, text)
    with pytest.raises(InputFileError) as e:
        read_columns(p, ("t", "x"))
    assert str(e.value) == f"{tmp_path}/{message}"


def test_read_columns_file_errors(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_columns(tmp_path / "none.csv", ("t",))
    with pytest.raises(InputFileError, match="is a directory"):
        read_columns(tmp_path, ("t",))
    with pytest.raises(InputFileError, match=r"not a UTF-8 text file \(byte 3\)"):
        bad = tmp_path / "b.csv"
        bad.write_bytes(b"t\n1\xff\n")
        read_columns(bad, ("t",))


def test_read_columns_missing_values_and_limits(tmp_path):
    p = _csv(tmp_path, "t,x,y\n0,1,\n1,NaN,2\n2,3\n3,4,5\n")
    tab = read_columns(p, ("t", "x", "y"), allow_missing=True)
    np.testing.assert_array_equal(np.isnan(tab["x"]), [False, True, False, False])
    np.testing.assert_array_equal(np.isnan(tab["y"]), [True, False, True, False])
    with pytest.raises(InputFileError, match=r":2: column y: empty"):
        read_columns(p, ("t", "x", "y"))
    with pytest.raises(InputFileError, match="column x is inf"):
        read_columns(_csv(tmp_path, "t,x\n0,inf\n", "inf.csv"), ("t", "x"), allow_missing=True)
    with pytest.raises(InputFileError, match="4 data rows, more than the limit of 3; raise it "
                                               "with --max-rows"):
        read_columns(p, ("t",), allow_missing=True, max_rows=3)
    with pytest.raises(InputFileError, match="4 data rows; need at least 20"):
        read_columns(p, ("t",), allow_missing=True, min_rows=20)
    every = read_columns(_csv(tmp_path, "a,b\n1,2\n", "ab.csv"), ("a",), all_columns=True)
    assert list(every.columns) == ["a", "b"] and math.isclose(every["b"][0], 2.0)
