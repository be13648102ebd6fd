"""Exceptions that the command line reports as one line, without a traceback.

Anything else that escapes is a bug and keeps its traceback.
"""


class LceError(Exception):
    """Base of the expected, user-facing errors of lcetaichi."""


class RunError(LceError):
    """A run cannot start or cannot go on (output folder in the way, engine refused the scene...)."""
