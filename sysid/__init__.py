"""Continuous-time system identification (SRIVC, time-delay SRIVC) of step responses.

Public API: ``identify(t, u, y, n_poles=3, n_zeros=0, delay="auto", max_delay_s=0.3,
dynamics=None, camera_rate_hz=None) -> Model``; ``Model.to_json()`` / ``Model.from_json()``;
``IdentificationFailed`` for results that fail their own checks.  Lower layers:
``sysid.srivc.srivc`` (known delay), ``sysid.delay.estimate_delay``, ``sysid.stepinfo``.
"""

from sysid.delay import IdentificationFailed
from sysid.identify import identify
from sysid.model_file import Model

__all__ = ["identify", "Model", "IdentificationFailed"]
