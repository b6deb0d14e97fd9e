"""Errors of the pipeline layer and the exit statuses they map to."""


class PipelineError(Exception):
    """Base class; ``exit_status`` is what the command line exits with."""

    exit_status = 1


class ConfigError(PipelineError):
    """Bad user input: configuration, override, command-line argument or file.

    The message is one line naming what is wrong, what was expected and what was given.
    """

    exit_status = 2


class SceneImportError(PipelineError):
    """A scene module of the package does not import (a bug, not bad input): exit status 1.

    Raised by :func:`pipeline.scenes.get` (and so by every composition, which registers every
    scene's schema) instead of silently leaving the scene out.
    """

    exit_status = 1


class ArchiveError(PipelineError):
    """An archive is unreadable, truncated, or fails its integrity checks."""

    exit_status = 2


class SolverFailure(PipelineError):
    """A scene's solver failed (no convergence, no meniscus, step-size underflow).

    ``dataset`` holds whatever was computed up to the failure; the runner writes it as an
    archive with ``status="failed"`` and the reason, and exits with status 1.
    """

    exit_status = 1

    def __init__(self, reason: str, dataset=None):
        super().__init__(reason)
        self.dataset = dataset
