"""Reporting: the paper's figures (:mod:`.figures`, needs matplotlib: ``mecanum[plots]``) and
tables (:mod:`.tables`).

:func:`mecanum.reproduce.run` puts them together into a report directory. Only the tables
are imported with the package, so the commands that write no figure (``compare``,
``sweep``) run without matplotlib; ``from mecanum.report import figures`` imports it.
"""

from . import tables

__all__ = ["figures", "tables"]
