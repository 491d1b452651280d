"""controllers: control allocation, nonlinear MPC, LQR and geometric SE(3) baselines and closed-loop tracking runs.

Builds on :mod:`mrctrl` (the model); never imported by it. Every controller satisfies the
:class:`mrctrl.protocols.Controller` protocol, so ``mrctrl.simulate(af, T, controller=...)`` runs it.
"""

from .allocation import (
    AllocationResult,
    AllocationStatus,
    BatchAllocationResult,
    InverseAllocator,
    PseudoInverseAllocator,
    QPAllocator,
    SequentialDesaturationAllocator,
    attainability_report,
)
from .geometric import GeometricController, GeometricGains
from .lqr import LQRController, LQRWeights
from .mpc import (
    NMPC,
    DisturbanceObserver,
    FallbackSource,
    MPCConfig,
    MPCResult,
    MPCStatus,
    MPCWeights,
    ObserverConfig,
)
from .tracking import TrackingMetrics, TrackingResult, TrackingScenario, run_scenario, write_outputs

__all__ = [
    "AllocationResult", "AllocationStatus", "BatchAllocationResult", "InverseAllocator", "PseudoInverseAllocator",
    "QPAllocator", "SequentialDesaturationAllocator", "attainability_report",
    "LQRController", "LQRWeights", "GeometricController", "GeometricGains",
    "NMPC", "DisturbanceObserver", "FallbackSource", "MPCConfig", "MPCResult", "MPCStatus", "MPCWeights",
    "ObserverConfig", "TrackingMetrics", "TrackingResult", "TrackingScenario", "run_scenario", "write_outputs",
]
