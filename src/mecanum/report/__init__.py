"""Reporting: the paper's figures (:mod:`.figures`) and tables (:mod:`.tables`).

:func:`mecanum.reproduce.run` puts them together into a report directory.
"""

from . import figures, tables

__all__ = ["figures", "tables"]
