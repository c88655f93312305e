"""Drive logs: what a robot records on one drive, read from and written to files.

:class:`~mecanum.logs.drive.DriveLog` is the in-memory form every consumer takes (replay,
calibration); :mod:`mecanum.logs.entries` names the WPILib DataLog entries the project writes
and, by default, reads.
"""

from .drive import DriveLog

__all__ = ["DriveLog"]
