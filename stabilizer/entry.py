"""Console entry points: run a click command under the CLI contract (DESIGN.md) - one-line
errors on stderr, never a traceback, exit 2 for bad input or usage and 3 for a computation
that ran but failed its own checks. Shared by `stabilize` and `stabilize-calibrate`."""

from __future__ import annotations

import click


def run_command(command: click.Command, argv, prog_name: str, label: str,
                failures: tuple[tuple[type[BaseException], str, int], ...]) -> int:
    """Exit code of `command` run on argv; failures = (exception type, message prefix, exit
    code), matched in order, for the project's own errors."""
    try:
        command.main(args=argv, prog_name=prog_name, standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo(f"{label}: aborted", err=True)
        return 2
    except click.UsageError as exc:
        click.echo(f"{label}: error: {exc.format_message()}", err=True)
        return 2
    except tuple(kind for kind, _, _ in failures) as exc:
        prefix, code = next((p, c) for kind, p, c in failures if isinstance(exc, kind))
        click.echo(f"{label}: {prefix}: {exc}", err=True)
        return code
    return 0
