"""Errors a user can act on.

Every error raised to a user derives from :class:`BctscanError`. Its message names the thing
that is wrong, where it is, and what to do; the CLI prints it as one line and exits non-zero,
the GUI shows it in a dialog. Anything else escaping the library is a bug.
"""

#: The command line's exit codes.
EXIT_CODES = {
    0: "done",
    1: (
        "a check ran and failed (store verify found damage, assess missed its targets, "
        "a batch job failed)"
    ),
    2: "the command line itself is wrong (unknown command or option, missing argument)",
    3: (
        "an input was refused (a file, image, calibration, study or argument; "
        "the message says what to do)"
    ),
    70: (
        "an internal error (a bug: please report it with the output of the same command "
        "run with -v)"
    ),
    130: "cancelled or interrupted",
}


class BctscanError(Exception):
    """A problem the user can fix. ``str(err)`` is the whole, one-line message.

    ``exit_code`` is what the command line returns for it: 3, a refused input (see
    :data:`EXIT_CODES`).
    """

    exit_code = 3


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


class StudyNotFoundError(StoreError):
    """There is no study at the location given; nothing was created there.

    Create one explicitly (``Study.create``, ``bctscan store init``).

    Parameters
    ----------
    message : str
        The one-line message.
    path : str
        The location that holds no study (kept as ``err.path``).
    """

    def __init__(self, message: str, *, path: str) -> None:
        super().__init__(message)
        self.path = path


class StudyExistsError(StoreError):
    """A study already exists where a new one was to be created; nothing changed.

    Parameters
    ----------
    message : str
        The one-line message.
    path : str
        The location of the existing study (kept as ``err.path``).
    """

    def __init__(self, message: str, *, path: str) -> None:
        super().__init__(message)
        self.path = path


class LoginError(StoreError):
    """A login was refused: wrong user name or password, or the account disabled.

    Parameters
    ----------
    message : str
        The one-line message (the same for every cause, so it tells nothing to a guesser).
    username : str
        The name tried (kept as ``err.username``).
    """

    def __init__(self, message: str, *, username: str) -> None:
        super().__init__(message)
        self.username = username


class LoginThrottledError(LoginError):
    """Too many failed logins in a row: try again after ``retry_after_s`` seconds.

    Parameters
    ----------
    message : str
        The one-line message ("try again in N s").
    username : str
        The name tried.
    retry_after_s : int
        Seconds to wait before the next try (kept as ``err.retry_after_s``).
    """

    def __init__(self, message: str, *, username: str, retry_after_s: int) -> None:
        super().__init__(message, username=username)
        self.retry_after_s = retry_after_s


class AccountLockedError(LoginError):
    """Locked after too many failed logins: only an admin can unlock it."""


class MissingExtraError(BctscanError):
    """A feature needs an optional part of bctscan that is not installed.

    Parameters
    ----------
    extra : str
        The extra's name, as in ``pip install 'bctscan[EXTRA]'`` (kept as ``err.extra``).
    what : str
        The feature that needs it, the start of the message ("the desktop app").
    """

    def __init__(self, extra: str, what: str) -> None:
        super().__init__(
            f"{what} needs the optional part bctscan[{extra}], which is not installed; "
            f"install it with: pip install 'bctscan[{extra}]'"
        )
        self.extra = extra


class Cancelled(BctscanError):
    """The user cancelled a long operation."""

    exit_code = 130
