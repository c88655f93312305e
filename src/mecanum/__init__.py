"""mecanum: model, control and simulate Mecanum-wheeled omni-directional vehicles.

Implements the system of "Position Rectification Control for Mecanum Wheeled
Omni-directional Vehicles" (Viboonchaicheep, Shimada, Kosaka): kinematics, Lagrangian wheel
dynamics, the digital servo inside a position loop, multi-rate sensing, and symptomatic and
preventive position rectification.
"""

from .errors import MecanumError
from .params import (
    EncoderParams,
    PositionParams,
    RectificationParams,
    ServoParams,
    TimingParams,
    VehicleParams,
    VisionParams,
)

__version__ = "0.1.0"


def backend() -> str:
    """Which path runs the kernels: ``"numba"`` (compiled) or ``"python"`` (plain Python +
    NumPy: numba not installed, not importable, ``NUMBA_DISABLE_JIT=1`` or
    ``MECANUM_BACKEND=python``). Decided once per process, at the first import of the
    kernels."""
    from ._jit import backend as _backend

    return _backend()


__all__ = [
    "EncoderParams",
    "MecanumError",
    "PositionParams",
    "RectificationParams",
    "ServoParams",
    "TimingParams",
    "VehicleParams",
    "VisionParams",
    "__version__",
    "backend",
]
