"""The one error type of the spec language, and the "did you mean" helper.

Every problem found in a spec is a :class:`SpecError` whose text is one line,
``path/to/spec.yaml:LINE:COL: <context>: <what is wrong>``.  The CLI prints
exactly that line and exits non-zero; nothing in the DSL raises anything else
for bad user input.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SpecError(ValueError):
    """A located, one-line problem in a spec.

    ``where`` is ``"file:line:col"`` (or ``""``), ``context`` names the term or
    section (``lin_vel_z``, ``init.joints``), ``message`` says what is wrong.
    ``str(err)`` joins them as ``where: context: message``.
    """

    def __init__(self, where: str, context: str, message: str):
        self.where = where
        self.context = context
        self.message = message
        super().__init__(": ".join(p for p in (where, context, message) if p))


def did_you_mean(name: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options``, or ``""`` when none is close."""
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def shift_where(where: str, col_offset: int) -> str:
    """``where`` moved ``col_offset`` columns to the right (for positions inside an expression)."""
    parts = where.rsplit(":", 2)
    if col_offset == 0 or len(parts) != 3 or not parts[1].isdigit() or not parts[2].isdigit():
        return where
    return f"{parts[0]}:{parts[1]}:{int(parts[2]) + col_offset}"
