"""The robot's camera, as the robot program sees it: pose fixes that arrive now and then.

A fix is the robot's field pose measured at ``capture_s`` (the FPGA clock, s) with the
standard deviations ``std_devs`` (x m, y m, heading rad) the camera reports it with (what
``addVisionMeasurement`` takes). In simulation, ``physics.py`` calls :meth:`Camera.deliver`
when a fix reaches the robot (its capture time plus the camera's latency); the robot
program drains :meth:`Camera.poll` once a loop. On a real robot this class would wrap the
coprocessor's output (PhotonVision's ``PhotonPoseEstimator``, a Limelight's NetworkTables
entries); the robot program would not change.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class Fix:
    """One pose fix: captured at ``capture_s`` (s, FPGA clock), field pose (x m, y m,
    heading rad, counter-clockwise), the standard deviations it is reported with."""

    capture_s: float
    x: float
    y: float
    heading: float
    std_devs: tuple[float, float, float]


class Camera:
    """A first-in first-out channel of fixes (one per robot program; no global state)."""

    def __init__(self) -> None:
        self._fixes: deque[Fix] = deque()

    def deliver(self, fix: Fix) -> None:
        """A fix has arrived (the simulator's side)."""
        self._fixes.append(fix)

    def poll(self) -> list[Fix]:
        """Every fix that arrived since the last poll, oldest first."""
        out = list(self._fixes)
        self._fixes.clear()
        return out
