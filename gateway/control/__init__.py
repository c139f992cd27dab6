"""Control core: estimator, master–slave controller, safety supervisor (SPEC §2–3).

Pure computation on floats and small objects; no I/O. mypy --strict.
"""

from gateway.control.controller import (
    ControllerGains,
    ControllerOptions,
    MasterSide,
    MasterSlaveController,
)
from gateway.control.estimator import CountsEstimator, lowpass_coefficient
from gateway.control.safety import (
    CLEAR_FAULT_COMMAND,
    Estimates,
    Fault,
    FaultCode,
    SafetyLimits,
    SafetySupervisor,
)

__all__ = [
    "CLEAR_FAULT_COMMAND",
    "ControllerGains",
    "ControllerOptions",
    "CountsEstimator",
    "Estimates",
    "Fault",
    "FaultCode",
    "MasterSide",
    "MasterSlaveController",
    "SafetyLimits",
    "SafetySupervisor",
    "lowpass_coefficient",
]
