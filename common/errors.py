"""The project's base exception.

Every error the project raises on purpose derives from :class:`ProjectError`, so a
caller can catch them all at once and a command line can report any of them in one
line; each package refines it (``features.errors``, ``generator.params.ParameterError``,
``common.cli.UsageError``, ...).
"""


class ProjectError(Exception):
    """Base class of every error the project raises on purpose."""
