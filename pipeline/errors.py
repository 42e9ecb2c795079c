"""The project's own error types.

Every message is one line that names the offending field (or file, row, column) and says how to fix it.
The CLI prints ``str(error)`` and exits 2; the GUI shows it in a notification.
"""

from __future__ import annotations


class WorkbenchError(ValueError):
    """Base class: bad input the user can fix. ``str(err)`` is a single line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class InputError(WorkbenchError):
    """A scenario file (CSV) or scenario request that cannot be used."""


class ParameterError(WorkbenchError):
    """A parameter set with an unknown key, wrong type or out-of-range value."""


class RobotError(WorkbenchError):
    """An unknown robot, a missing URDF or frame, or an unreachable pose."""
