"""Run a click command under the contract: one line on stderr per outcome, fixed exit codes.

``PROG: error: MESSAGE`` (2) for usage errors and `BadInput`, ``PROG: failed: MESSAGE`` (3)
for `FailedCheck`, ``PROG: interrupted`` (130) for Ctrl-C and SIGTERM, ``PROG: internal
error: Type: message`` (1) for anything else; a closed stdout pipe (``| head``) ends quietly
with 130 as well, the reader having interrupted the command. SIGTERM is turned into
KeyboardInterrupt while the command runs, so ``finally`` blocks and context managers clean up
on a plain ``kill`` too.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

import click

from clikit.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILED_CHECK,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    BadInput,
    FailedCheck,
)

_NoArgsIsHelp = getattr(click.exceptions, "NoArgsIsHelpError", ())
"""click >= 8.2 raises it for a bare group; its message is the whole help text."""

Known = tuple[type[BaseException], str, int]
"""(exception type, label printed after ``PROG:``, exit code) for a command's own errors."""


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _say(prog: str, label: str, message: str = "") -> None:
    text = " ".join(str(message).split())  # one line, whatever the message holds
    click.echo(f"{prog}: {label}: {text}" if text else f"{prog}: {label}", err=True)


def _invoke(command: click.Command, args: list[str], prog: str) -> int:
    """Parse and run; the callback's int return value is the exit code."""
    with command.make_context(prog, args) as ctx:
        rv = command.invoke(ctx)
    return rv if isinstance(rv, int) and not isinstance(rv, bool) else 0


def run(command: click.Command, argv: Sequence[str] | None = None, prog: str | None = None,
        known: Sequence[Known] = ()) -> int:
    """Exit code of ``command`` run on ``argv`` (default ``sys.argv[1:]``) under the contract.

    ``known`` maps a command's own exception types to a label and an exit code (checked before
    the generic ones), e.g. ``((BusFault, "stopped, torque off", 3),)``.
    """
    prog = prog or command.name or os.path.basename(sys.argv[0])
    args = list(sys.argv[1:] if argv is None else argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if main_thread else None
    if previous is None:  # installed outside Python: restore the default afterwards
        previous = signal.SIG_DFL
    try:
        with warnings.catch_warnings():
            # a library's RuntimeWarning is never the one line the contract promises: the
            # commands check results themselves and say what went wrong
            warnings.simplefilter("ignore")
            return _invoke(command, args, prog)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except (KeyboardInterrupt, click.exceptions.Abort):
        _say(prog, "interrupted")
        return EXIT_INTERRUPTED
    except _NoArgsIsHelp:
        _say(prog, "error", f"missing command (see {prog} --help)")
        return EXIT_BAD_INPUT
    except click.ClickException as exc:
        _say(prog, "error", exc.format_message())
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # the reader of stdout went away (``| head``): nothing left to tell anyone
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - flushed at interpreter exit
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - the contract is "never a traceback"
        for kind, label, code in known:
            if isinstance(exc, kind):
                _say(prog, label, str(exc))
                return code
        if isinstance(exc, BadInput):
            _say(prog, "error", str(exc))
            return EXIT_BAD_INPUT
        if isinstance(exc, FailedCheck):
            _say(prog, "failed", str(exc))
            return EXIT_FAILED_CHECK
        _say(prog, "internal error", f"{exc.__class__.__name__}: {exc}")
        return EXIT_INTERNAL
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
