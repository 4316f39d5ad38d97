"""Continuous-time system identification (SRIVC, time-delay SRIVC) of step responses.

Public API: ``identify(t, u, y, structure=ModelStructure(), delay="auto", dynamics=None,
camera_rate_hz=None, options=IdentifyOptions()) -> Model``, with ``DelaySearch`` for another
delay bound or grid; ``Model.to_json()`` / ``Model.from_json()``; ``IdentificationFailed`` for
results that fail their own checks; ``step_info`` / ``StepInfo`` (paper Table 2's step
characteristics) and ``horizon_steps`` (k = ceil(tau_d / camera period)).  Lower layers:
``sysid.srivc.srivc`` (known delay), ``sysid.delay.estimate_delay``.

Names are imported from their modules on first use (`clikit.lazy`), so importing a
sub-package such as ``sysid.kincal`` loads no SRIVC, scipy.signal or python-control.
"""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "sysid.options": ("DelaySearch", "IdentifyOptions", "ModelStructure"),
    "sysid.delay": ("IdentificationFailed",),
    "sysid.model_file": ("Model",),
    "sysid.stepinfo": ("horizon_steps", "step_info", "StepInfo"),
    "sysid.identification": ("identify",),
})
