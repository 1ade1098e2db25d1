"""Exceptions raised by the :mod:`features` package.

All of them derive from :class:`FeaturesError`, so a caller can catch every
feature-extraction failure at once; the concrete classes also derive from
:class:`ValueError` because each one reports input that cannot be processed.
"""

from common.errors import ProjectError


class FeaturesError(ProjectError):
    """Base class of every error raised by :mod:`features`."""


class IdentificationError(FeaturesError, ValueError):
    """The modal identification cannot run on the given input.

    Raised for records too short for the block rows of a band, sample rates
    too low for a band, non-finite samples or malformed arrays. The message
    says what to change.
    """


class RecordingError(FeaturesError, ValueError):
    """A recording is malformed or inconsistent (shape, channels, metadata)."""
