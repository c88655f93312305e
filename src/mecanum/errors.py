"""The one error type of the package."""

from __future__ import annotations


class MecanumError(ValueError):
    """Bad input: the message names the field, the value that arrived and what was expected."""


class MecanumWarning(UserWarning):
    """Input that runs but probably not as meant (the message names the field)."""
