"""Progress bars for the long commands (``rma eval | play | train``, ``rewardspec consistency``).

One rule everywhere: a bar (tqdm, on stderr, with rate and ETA) is drawn only
when stderr is a terminal and ``CI`` is unset; in CI, in logs and in pipes the
bar is silent, so captured output holds results only.  ``RMA_PROGRESS=1``
forces the bar on and ``RMA_PROGRESS=0`` off.  A bar can count items
(policy steps, frames, checks) or wall-clock seconds (``seconds=True``: the
``--max-minutes`` training bar).
"""

from __future__ import annotations

import os
import sys


def interactive() -> bool:
    """True when progress bars should be drawn (stderr is a terminal, not CI; ``RMA_PROGRESS`` overrides)."""
    forced = os.environ.get("RMA_PROGRESS", "")
    if forced in ("0", "1"):
        return forced == "1"
    if os.environ.get("CI"):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


class Bar:
    """A tqdm bar when :func:`interactive`, else a silent no-op with the same methods.

    ``total`` counts ``unit`` items, or seconds when ``seconds=True`` (then
    :meth:`set` moves the bar to an absolute elapsed time); ``initial`` is
    where a resumed count starts (not counted in the rate).
    """

    def __init__(self, total: float, desc: str, unit: str = "step", seconds: bool = False, initial: float = 0,
                 enabled: bool | None = None):
        self._bar = None
        if not (interactive() if enabled is None else enabled):
            return
        from tqdm import tqdm

        fmt = None
        if seconds:  # the rate of a clock is meaningless: show elapsed/total seconds, ETA and the postfix
            fmt = "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}{postfix}]"
        self._bar = tqdm(total=total, desc=desc, unit=unit, bar_format=fmt, dynamic_ncols=True, file=sys.stderr,
                         initial=initial, leave=True)

    @property
    def active(self) -> bool:
        """Whether a bar is being drawn."""
        return self._bar is not None

    def update(self, n: float = 1) -> None:
        """Advance by ``n`` items."""
        if self._bar is not None:
            self._bar.update(n)

    def set(self, position: float) -> None:
        """Move to an absolute position (elapsed seconds of a ``seconds`` bar), never past the total."""
        if self._bar is not None:
            self._bar.update(min(position, self._bar.total) - self._bar.n)

    def describe(self, desc: str) -> None:
        """Change the label in front of the bar (e.g. the stage now running)."""
        if self._bar is not None:
            self._bar.set_description_str(desc)

    def note(self, text: str) -> None:
        """Text after the rate and ETA (e.g. the latest metrics)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=True)

    def write(self, text: str) -> None:
        """Print a line to stdout without tearing the bar."""
        if self._bar is not None:
            self._bar.write(text, file=sys.stdout)
        else:
            print(text, flush=True)

    def close(self) -> None:
        """Finish the bar (it stays on screen with its final numbers)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
