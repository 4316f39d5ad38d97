"""Output files: checked before any work starts, never overwritten without --force, written
atomically (a temporary file in the same directory, fsync, rename; nothing left behind on
any failure, Ctrl-C included) with the permissions the umask gives, as ``open()`` would."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from clikit.errors import BadInput


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output(path: str | Path | None, force: bool, option: str,
                 directory: bool = False) -> Path | None:
    """The output path, or BadInput (exit 2) before any work if it cannot be written: parent
    missing, not a directory or not writable, a directory where a file is expected (a file
    where a directory is expected, with ``directory``), or an existing output without
    ``force``. None passes through (option not given).

    With ``directory`` and ``force`` an existing directory passes: the caller must make sure
    it is one the tool wrote itself before replacing it.
    """
    if path is None:
        return None
    p = Path(path)
    parent = p.parent
    if directory and (p.is_file() or (p.exists() and not p.is_dir())):
        raise BadInput(f"{option} {p}: is a file, expected a directory")
    if not directory and p.is_dir():
        raise BadInput(f"{option} {p}: is a directory, expected a file")
    if not parent.exists():
        raise BadInput(f"{option} {p}: directory {parent} does not exist")
    if not parent.is_dir():
        raise BadInput(f"{option} {p}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BadInput(f"{option} {p}: directory {parent} is not writable")
    if (p.exists() or p.is_symlink()) and not force:
        raise BadInput(f"{option} {p}: exists; use --force to overwrite")
    _probe(parent, p, option)
    return p


def _probe(parent: Path, p: Path, option: str) -> None:
    """Create and remove a temporary file in parent: the one sure test that the output can
    be written (root passes os.access everywhere; /proc, read-only mounts, full disks)."""
    try:
        fd, name = tempfile.mkstemp(dir=parent, prefix=f".{p.name}.", suffix=".tmp")
    except OSError as exc:
        raise BadInput(f"{option} {p}: cannot write in {parent} "
                       f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to (e.g. ``fig.savefig(tmp, format="png")``);
    renamed onto ``path`` when the block ends normally, removed on any exception."""
    target = Path(path)
    if target.is_dir():
        raise BadInput(f"{target}: is a directory, expected a file")
    try:
        fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise BadInput(f"{target}: cannot write ({exc.strerror or exc})") from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp made it 0600
        os.replace(tmp, target)
    except OSError as exc:  # disk full, the directory vanished, ...: the user's environment
        tmp.unlink(missing_ok=True)
        raise BadInput(f"{target}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: str | bytes, encoding: str = "utf-8") -> None:
    """Write text or bytes to ``path`` atomically (see `atomic_path`)."""
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding=encoding)


def save_png(fig, path: str | Path, dpi: int) -> None:
    """Write a matplotlib figure as PNG atomically, whatever the file name's extension."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def json_ready(o):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None (JSON has no NaN)."""
    if isinstance(o, dict):
        return {str(k): json_ready(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_ready(v) for v in o]
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def read_option_file(path: str | Path, option: str) -> str:
    """The UTF-8 text of the file an option names; BadInput '<option> <path>: ...' if unreadable."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BadInput(f"{option} {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"{option} {path}: cannot read ({exc})") from None
