"""The one error type of the package."""

from __future__ import annotations


class MecanumError(ValueError):
    """Bad input: the message names the field, the value that arrived and what was expected."""


class MecanumWarning(UserWarning):
    """Input that runs but probably not as meant (the message names the field)."""


class SimulationDiverged(MecanumError):
    """A run whose state turned non-finite (NaN or infinite) at simulated time ``t`` s (None:
    found only in the final metrics, at or before ``t_max``). Nothing of the run is written;
    the command line exits with code 3. ``run``: the run's name where several ran (a sweep's
    row), which leads the message."""

    def __init__(
        self, t: float | None, what: str, t_max: float | None = None, run: str | None = None
    ) -> None:
        self.t = t
        self.what = what
        self.t_max = t_max
        self.run = run
        when = f"t = {t:.6g} s" if t is not None else f"t <= {t_max:.6g} s"
        lead = f"{run}: " if run else ""
        super().__init__(f"{lead}diverged at {when} ({what} became non-finite)")

    def __reduce__(self):  # keep the fields through pickling (multiprocessing)
        return (type(self), (self.t, self.what, self.t_max, self.run))
