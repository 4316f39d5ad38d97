"""The command-line contract shared by every console script (docs/design.md, "CLI contract").

One small layer, importing nothing of the project, so that the pure-numerics packages
(`sysid`, `predict`) may depend on it:

- errors and exit codes (`clikit.errors`): 0 ok, 2 bad input or usage, 3 a computation that
  ran but failed its own checks, 130 interrupted (Ctrl-C or SIGTERM), 1 internal error;
- the runner (`clikit.runner.run`): every outcome is at most one line on stderr, never a
  traceback;
- shared options with one help text each and click types that reject NaN, infinities and
  out-of-range values naming the option (`clikit.options`);
- output paths: early checks, refuse-to-overwrite without --force, atomic writes honouring
  the umask (`clikit.output`);
- one CSV column reader with one input error carrying FILE:LINE (`clikit.csvread`);
- the progress bar of long work, on a terminal only (`clikit.progress`);
- lazy public names for packages (`clikit.lazy`).
"""

from clikit.csvread import (
    MAX_ABS_TIME_S,
    MISSING_CELLS,
    ROWS_OPTION,
    Table,
    check_magnitude,
    check_seconds,
    read_columns,
)
from clikit.errors import (
    COMMANDS,
    EXIT_BAD_INPUT,
    EXIT_CODES_HELP,
    EXIT_FAILED_CHECK,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    BadInput,
    FailedCheck,
    InputFileError,
    epilog,
)
from clikit.options import (
    CONTEXT_SETTINGS,
    NON_NEGATIVE_FLOAT,
    NON_NEGATIVE_INT,
    POSITIVE_FLOAT,
    POSITIVE_INT,
    FiniteFloat,
    IntList,
    duration_option,
    force_option,
    json_option,
    seed_option,
)
from clikit.output import (
    atomic_path,
    check_output,
    json_ready,
    read_option_file,
    save_png,
    write_atomic,
)
from clikit.progress import progress_bar
from clikit.runner import run

__all__ = [
    "BadInput", "COMMANDS", "CONTEXT_SETTINGS", "EXIT_BAD_INPUT", "EXIT_CODES_HELP",
    "EXIT_FAILED_CHECK", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OK", "FailedCheck",
    "FiniteFloat",
    "InputFileError", "IntList", "MAX_ABS_TIME_S", "MISSING_CELLS", "NON_NEGATIVE_FLOAT",
    "NON_NEGATIVE_INT", "POSITIVE_FLOAT", "POSITIVE_INT", "ROWS_OPTION", "Table", "atomic_path",
    "check_magnitude", "check_output", "check_seconds", "duration_option", "epilog", "force_option",
    "json_option", "json_ready", "progress_bar", "read_columns", "read_option_file", "run",
    "save_png",
    "seed_option", "write_atomic",
]
