"""The one errors module of the core: every error the package raises on bad input."""


class PistonTriboError(Exception):
    """Base of every error raised by pistontribo_ros."""


class ConfigError(PistonTriboError, ValueError):
    """A parameter is missing, unknown, of the wrong type/unit, or out of range."""

    def __init__(self, key: str, reason: str):
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}")


class TraceError(PistonTriboError, ValueError):
    """A measured pressure trace (CSV) or bench data file is malformed."""


class ConvergenceError(PistonTriboError, RuntimeError):
    """An iteration did not converge and the caller asked for it to be fatal."""


class SolverInputError(PistonTriboError, ValueError):
    """Arguments of a lubrication solve are inconsistent (shape, sign, NaN)."""


class SolveInterrupted(PistonTriboError, RuntimeError):
    """A solve was stopped on request (a node shutting down) before it finished."""
