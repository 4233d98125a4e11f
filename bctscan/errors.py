"""Errors a user can act on.

Every error raised to a user derives from :class:`BctscanError`. Its message names the thing
that is wrong, where it is, and what to do; the CLI prints it as one line and exits non-zero,
the GUI shows it in a dialog. Anything else escaping the library is a bug.
"""


class BctscanError(Exception):
    """A problem the user can fix. ``str(err)`` is the whole, one-line message."""

    exit_code = 2


class InputError(BctscanError, ValueError):
    """A file or argument is missing, unreadable or inconsistent."""


class CalibrationError(BctscanError):
    """A calibration could not be computed, or is too poor to be trusted."""


class ReconstructionError(BctscanError):
    """The pipeline could not produce a trustworthy surface from this image pair."""


class DeviceError(BctscanError):
    """A camera or projector is missing, busy or failed."""


class StoreError(BctscanError):
    """The study store refused an operation or found damage."""


class Cancelled(BctscanError):
    """The user cancelled a long operation."""

    exit_code = 130
