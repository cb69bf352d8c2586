"""The one user-facing error type of the trainer."""

from __future__ import annotations


class RMAError(Exception):
    """A bad flag, spec, checkpoint or run directory.

    The CLI prints it as one line (``rma: error: <message>``) and exits with status 2.
    """


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name if it has none), for a one-line error."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]
