"""pyfrc's standard tests: each mode runs without an exception."""

from pyfrc.tests import *  # noqa: F403
