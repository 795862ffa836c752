"""Domain exceptions. Each subclasses a builtin so ``except ValueError`` still works."""

from __future__ import annotations

__all__ = ["SmconeError", "PlantError", "SurfaceError", "ScenarioError", "ModelError",
           "DesignError", "OutputError", "MissingDependency", "ExecutorError"]


class SmconeError(Exception):
    """Base class of every error raised on purpose by smcone."""


class PlantError(SmconeError, ValueError):
    """The plant matrices are malformed, non-finite or uncontrollable."""


class SurfaceError(SmconeError, ValueError):
    """A sliding surface is malformed or its reduced-order dynamics are not Hurwitz."""


class ScenarioError(SmconeError, ValueError):
    """A scenario field is unknown, missing or has a bad value; the message names the field."""


class ModelError(SmconeError, ValueError):
    """An MJCF model is missing or lacks the named joints, actuators or sites."""


class DesignError(SmconeError, ValueError):
    """A design request cannot be met; the message names the target and the best value."""


class OutputError(SmconeError, OSError):
    """An output folder cannot be written: a file, read-only, or locked by another run."""


class MissingDependency(SmconeError, ImportError):
    """An optional package (``pyarrow``, ``distributed``) is needed and not installed."""


class ExecutorError(SmconeError, RuntimeError):
    """The executor failed (a worker process died, the Dask scheduler is unreachable)."""
