"""The one exception root of dynid and its subclasses.

Every error a user can cause (a bad file, an infeasible request, data that cannot
identify the model) is a `DynidError`. Its message is a single line that names the
file (when there is one), says what is wrong, and how to fix it; the CLI prints it as
is and exits with status 1. Anything else escaping the library is a bug in dynid.
"""

from __future__ import annotations

from pathlib import Path


class DynidError(Exception):
    """Base of every error dynid reports to a user.

    Parameters
    ----------
    problem : str
        What is wrong, in one sentence.
    path : str or Path, optional
        The file the problem is in; prefixed to the message.
    hint : str, optional
        How to fix it; appended to the message.
    """

    def __init__(self, problem: str, *, path: str | Path | None = None, hint: str | None = None) -> None:
        self.problem = problem
        self.path = None if path is None else str(path)
        self.hint = hint
        super().__init__(self._compose())

    def _compose(self) -> str:
        text = self.problem.strip().replace("\n", " ")
        if self.path is not None:
            text = f"{self.path}: {text}"
        if self.hint:
            text = f"{text.rstrip('.')}. {self.hint.strip()}"
        return text


class RobotFileError(DynidError):
    """A URDF or DH/TOML robot description is malformed, unsafe or unsupported."""


class ParameterFileError(DynidError):
    """A named parameter file (JSON) is malformed or does not match the robot."""


class LogFormatError(DynidError):
    """A log (CSV, MCAP, rosbag2) cannot be read or mapped to the robot's joints."""


class SignalError(DynidError):
    """A log can be read but is unusable as a signal: gaps, too short for the filter, time going back."""


class RankDeficientError(DynidError):
    """The data do not excite every base parameter of the model."""


class TrajectoryInfeasibleError(DynidError):
    """An excitation trajectory cannot satisfy the requested limits."""


class SimulationError(DynidError):
    """A simulation diverged or was asked for something impossible."""


class OutputError(DynidError):
    """An output file cannot be written where the user asked (a parent is a file, no permission)."""


class ConfigurationError(DynidError):
    """A joint configuration or state cannot be analyzed: wrong length, outside the limits, singular."""


class ModelFileError(DynidError):
    """A model.json or regressor .npz file is malformed or does not match the robot/log."""


class ConsistencyError(DynidError):
    """No physically consistent standard parameters reproduce an identified model's base parameters."""


class PayloadError(DynidError):
    """A payload file that cannot be read or used."""


class EffortError(DynidError):
    """A log's efforts are not the joint torques a fit needs (gravity removed, currents taken for torques)."""


class DriveGainError(DynidError):
    """Drive gains cannot be identified from the given logs (motion, payload, effort kind)."""
