"""Errors of `owmm view` a user can cause (one line on stderr, exit 2)."""

from __future__ import annotations

from owmm_logs.errors import OwmmError


class ViewError(OwmmError):
    """The view cannot be made: a bad replay run, an unwritable output, a bad model file."""


class ReplayNotFoundError(ViewError):
    pass


class ReplayMismatchError(ViewError):
    pass


class OutputError(ViewError):
    pass


class ViewerError(ViewError):
    """A live viewer could not be started or served."""

