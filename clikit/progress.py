"""The progress bar every long command shows (docs/design.md, conventions): tqdm on stderr
while stderr is a terminal, silent when it is piped or captured, so stdout stays one JSON
object and logs stay clean."""

from __future__ import annotations

import sys


def progress_bar(total: float | None, desc: str | None, unit: str):
    """A tqdm bar of `total` `unit`s (None: open-ended), cleared when it closes."""
    from tqdm import tqdm  # a command's --help never pays for it

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                disable=not sys.stderr.isatty())
