"""The exception family of gpdmp.

Only the CLI catches these and turns them into a one-line message and a non-zero exit code.
A message says what failed, what was expected versus what was found, and how to fix it.
"""

from __future__ import annotations

import errno


class GpdmpError(Exception):
    """Base class of every error gpdmp raises on purpose (bad input, failed fit, ...)."""


class ConfigError(GpdmpError):
    """A configuration file or a command-line option is invalid."""


class RecordingError(GpdmpError):
    """A raw recording cannot be read or processed."""


class FitError(GpdmpError):
    """A GP or a baseline regressor cannot be fitted to the demonstrations."""


class ModelFileError(GpdmpError):
    """A demos, model or replay file is missing, of the wrong kind, or of an unknown version."""


class OutputError(GpdmpError):
    """An output cannot be written where it was asked for: two outputs (or an output and an
    input) are one file, it is a folder or a special file, read-only, or its folder is missing
    or not writable."""


class ReplayError(GpdmpError):
    """A replay cannot be run with the options given."""


class IKError(GpdmpError):
    """Inverse kinematics failed (reserved for the robot replay)."""


class GpdmpWarning(UserWarning):
    """A warning emitted by gpdmp itself (tests turn these into errors)."""


def os_error_line(exc: OSError) -> str:
    """One line for an OSError: what, which path, and the fix."""
    what = exc.strerror or str(exc)
    path = exc.filename if exc.filename is not None else ""
    fix = {
        errno.ENOSPC: "free space on that disk or write elsewhere",
        errno.EDQUOT: "free space within your quota or write elsewhere",
        errno.EACCES: "check the permissions or write elsewhere",
        errno.EPERM: "check the permissions or write elsewhere",
        errno.EROFS: "the file system is read-only: write elsewhere",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EISDIR: "give a file name, not a folder",
        errno.ENOENT: "check the path",
    }.get(exc.errno or 0)
    line = f"{what}: {path}" if path else what
    return f"{line} ({fix})" if fix else line
