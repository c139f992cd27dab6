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

__all__ = [
    "ControllerGains",
    "ControllerOptions",
    "CountsEstimator",
    "MasterSide",
    "MasterSlaveController",
    "lowpass_coefficient",
]
