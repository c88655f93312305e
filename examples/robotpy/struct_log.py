"""WPILib struct log entries the robot program writes by hand.

robotpy 2026.2.2's ``wpiutil.log.StructLogEntry`` raises ``ValueError: Object is closed``
on construction here, and ``MecanumDriveWheelPositions`` has no ``WPIStruct`` in
robotpy-wpimath 2026.2.2; so the entries are raw entries of type ``struct:<Name>`` with
the schemas WPILib registers for them (``/.schema/struct:<Name>``), byte for byte what
WPILib's own struct entries write (little-endian doubles), so AdvantageScope and the
project's reader decode them as WPILib's.
"""

from __future__ import annotations

import struct

from wpiutil.log import DataLog, RawLogEntry

SCHEMAS = {
    "Rotation2d": "double value",
    "Translation2d": "double x;double y",
    "Pose2d": "Translation2d translation;Rotation2d rotation",
    "MecanumDriveWheelPositions": (
        "double front_left;double front_right;double rear_left;double rear_right"
    ),
}
"""WPILib's struct schemas of the types logged here."""

DEPENDS = {"Pose2d": ("Translation2d", "Rotation2d")}
"""Nested structs, whose schemas must be registered too."""

DOUBLES = {"Rotation2d": 1, "Pose2d": 3, "MecanumDriveWheelPositions": 4}
"""How many doubles each type packs into."""


def _register(log: DataLog, type_name: str) -> None:
    for inner in DEPENDS.get(type_name, ()):
        _register(log, inner)
    log.addSchema(f"struct:{type_name}", "structschema", SCHEMAS[type_name])


class StructEntry:
    """A ``struct:<type_name>`` entry of ``log``; ``append(values, timestamp_us)`` takes the
    struct's doubles in schema order (Pose2d: x m, y m, heading rad)."""

    def __init__(self, log: DataLog, name: str, type_name: str) -> None:
        _register(log, type_name)
        self._n = DOUBLES[type_name]
        self._entry = RawLogEntry(log, name, "", f"struct:{type_name}")

    def append(self, values, timestamp_us: int = 0) -> None:
        """Log one value (``timestamp_us`` 0: now, on the log's clock)."""
        self._entry.append(struct.pack(f"<{self._n}d", *values), int(timestamp_us))
