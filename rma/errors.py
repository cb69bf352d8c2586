"""The one user-facing error type of the trainer."""

from __future__ import annotations


class RMAError(Exception):
    """A bad flag, spec, checkpoint or run directory.

    The CLI prints it as one line (``rma: error: <message>``) and exits with status 2.
    """
