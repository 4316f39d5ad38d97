"""What a caller of `sysid.identify` chooses, as small values: the model structure, the
delay search and the fit options.

Plain data with no numerics behind it, so the CLI shows these defaults in ``--help`` without
loading SRIVC; every default (``--poles``, ``--zeros``, ``--max-delay``, ``--min-fit``) has its
one home here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelStructure:
    """B(s)/A(s) with A monic of degree ``n_poles`` and B of degree ``n_zeros`` < ``n_poles``.

    The default is the paper's servo loop: third order, no zeros (docs/reference.md §2).
    """

    n_poles: int = 3
    n_zeros: int = 0

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of theta = [a_1..a_n, b_0..b_m], the order of SRIVC's parameters."""
        return tuple(f"a{i}" for i in range(1, self.n_poles + 1)) + tuple(
            f"b{j}" for j in range(self.n_zeros + 1)
        )


@dataclass(frozen=True)
class DelaySearch:
    """Estimate the input delay over [0, ``max_delay_s``]: a grid of ``n_grid`` delays, then at
    most ``max_gauss_newton`` Gauss–Newton steps from the best grid point (`sysid.delay`).

    The default bound, 0.3 s, is several times the servos' delay (~0.08 s, docs/reference.md
    §2) and short against a step record.
    """

    max_delay_s: float = 0.3
    n_grid: int = 40
    max_gauss_newton: int = 30


@dataclass(frozen=True)
class IdentifyOptions:
    """How `identify` prepares the record and which fit it accepts.

    - ``min_fit``: sanity limit on the NRMSE fit (1 is perfect); a worse fit raises
      ``IdentificationFailed``.
    - ``subtract_rest``: identify deviations from the rest point (u[0] and the mean of y
      before the command first changes); False for records that start from zero state with
      u[0] != 0 (a PRBS).
    - ``resample``: fit a short record whose stamps only jitter on the regular grid of its
      median period (fast ``lfilter`` path); False keeps the exact per-interval
      discretisation.
    """

    min_fit: float = 0.5
    subtract_rest: bool = True
    resample: bool = True
