"""Errors of `owmm serve` a user can cause (one line on stderr, exit 2)."""

from __future__ import annotations

from owmm_logs.errors import OwmmError


class ServeError(OwmmError):
    """The logs cannot be served: a bad log or replay run, a missing extra, a busy port."""
