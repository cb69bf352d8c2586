"""The one error type of the spec language, and the helpers that keep its text one short line.

Every problem found in a spec is a :class:`SpecError` whose text is one line,
``path/to/spec.yaml:LINE:COL: <context>: <what is wrong>``.  The CLI prints
exactly that line and exits non-zero; nothing in the DSL raises anything else
for bad user input.  User text quoted in a message goes through
:func:`excerpt`, and every part of the line is cut to a bounded length, so a
1 MB name or a foreign file never floods the terminal.  ``rewardspec check``
reports every error of a file: a :class:`SpecError` may carry the others in
``errors``.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence

MAX_WHERE = 160  # characters of "file:line:col" kept (the path is cut in the middle)
MAX_CONTEXT = 64
MAX_MESSAGE = 200


def bounded_text(value, depth: int = 0) -> str:
    """A short text of any YAML value that reads at most a few of its items (never the ``repr`` of all of it)."""
    if isinstance(value, str):
        return repr(value[:40] + ("..." if len(value) > 40 else ""))
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 40:
        return f"a {value.bit_length()}-bit integer"
    if isinstance(value, dict):
        if depth >= 2:
            return "{...}"
        parts = [f"{bounded_text(k, depth + 1)}: {bounded_text(v, depth + 1)}" for k, v in list(value.items())[:4]]
        return "{" + ", ".join(parts) + (", ..." if len(value) > 4 else "") + "}"
    if isinstance(value, (list, tuple)):
        if depth >= 2:
            return "[...]"
        parts = [bounded_text(v, depth + 1) for v in value[:4]]
        return "[" + ", ".join(parts) + (", ..." if len(value) > 4 else "") + "]"
    return repr(value)[:60]


def excerpt(text, limit: int = 40) -> str:
    """``text`` as one printable line of at most ``limit`` characters (control characters escaped, cut with ...).

    A value that is not a string is shown by :func:`bounded_text`, whatever its size.
    """
    text = text if isinstance(text, str) else bounded_text(text)
    out = []
    for ch in text[: limit + 1]:
        out.append(ch if ch.isprintable() else ascii(ch)[1:-1])
    flat = "".join(out)
    return flat if len(flat) <= limit and len(text) <= limit else flat[: max(limit - 3, 0)] + "..."


def _cut_middle(text: str, limit: int) -> str:
    text = excerpt(text, 10 * limit)
    if len(text) <= limit:
        return text
    half = (limit - 3) // 2
    return text[:half] + "..." + text[-(limit - 3 - half):]


class SpecError(ValueError):
    """A located, one-line problem in a spec.

    ``where`` is ``"file:line:col"`` (or ``""``), ``context`` names the term or
    section (``lin_vel_z``, ``init.joints``), ``message`` says what is wrong.
    ``str(err)`` joins them as ``where: context: message``, each part cut to a
    bounded length.  ``errors`` lists every problem found (this one first);
    :meth:`collect` builds one error out of several.
    """

    def __init__(self, where: str, context: str, message: str):
        self.where = _cut_middle(where, MAX_WHERE)
        self.context = excerpt(context, MAX_CONTEXT)
        self.message = excerpt(message, MAX_MESSAGE)
        self.errors: tuple[SpecError, ...] = (self,)
        super().__init__(": ".join(p for p in (self.where, self.context, self.message) if p))

    @classmethod
    def collect(cls, errors: Sequence[SpecError]) -> SpecError:
        """One error standing for ``errors`` (in order): the first one's text, all of them in ``errors``."""
        every = tuple(e2 for e in errors for e2 in e.errors)
        first = every[0]
        more = f" (and {len(every) - 1} more: rewardspec check lists them)" if len(every) > 1 else ""
        out = cls(first.where, first.context, excerpt(first.message, MAX_MESSAGE - len(more)) + more)
        out.errors = every
        return out

    def lines(self) -> list[str]:
        """Every error this one carries, one line each."""
        return [str(e) for e in self.errors]


class FollowsError(SpecError):
    """A check that cannot go on because of an error reported elsewhere (e.g. an expression reads a param
    whose own definition failed); :class:`Collector` drops it, so each mistake is reported once."""


class Collector:
    """Collects the errors of independent checks, so that ``rewardspec check`` can report all of them.

    A :class:`FollowsError` is not recorded: the error it follows from already is.
    """

    def __init__(self):
        self.found: list[SpecError] = []

    def attempt(self, fn, default=None):
        """``fn()``, or ``default`` after recording its SpecError(s)."""
        try:
            return fn()
        except FollowsError:
            return default
        except SpecError as exc:
            self.add(exc)
            return default

    def add(self, err: SpecError):
        """Record ``err`` (and the errors it carries)."""
        self.found.extend(e for e in err.errors if not isinstance(e, FollowsError))

    def raise_any(self):
        """Raise every error found so far as one SpecError (sorted by file position), if there is any."""
        if self.found:
            raise SpecError.collect(sorted(self.found, key=_position))


def _position(err: SpecError):
    parts = err.where.rsplit(":", 2)
    if len(parts) == 3 and parts[1].isdigit() and parts[2].isdigit():
        return (parts[0], int(parts[1]), int(parts[2]))
    return (err.where, 0, 0)


def did_you_mean(name: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options``, or ``""`` when none is close."""
    if len(name) > 100:  # nothing we offer is that long; skip the comparison
        return ""
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def shift_where(where: str, col_offset: int) -> str:
    """``where`` moved ``col_offset`` columns to the right (for positions inside an expression)."""
    parts = where.rsplit(":", 2)
    if col_offset == 0 or len(parts) != 3 or not parts[1].isdigit() or not parts[2].isdigit():
        return where
    return f"{parts[0]}:{parts[1]}:{int(parts[2]) + col_offset}"
