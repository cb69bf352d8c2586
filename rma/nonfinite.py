"""Non-finite values in an env step: which envs, and which reward term, observation or state field.

:func:`find_nonfinite` is the one detector (pure tensor ops, no host sync, so it runs inside every
env step on any device).  :class:`NonfiniteCounter` sums its counts on the device over a logging
window; :meth:`NonfiniteCounter.read` is the one host transfer, once per iteration.

Names of what went non-finite (the ``nonfinite/<name>`` columns of ``metrics.csv``)::

    term/<reward term>   a compiled reward term (scaled, before * dt)
    reward_sum           the total is not finite although every term is (an overflow: two terms of 1e38)
    obs/<block>          a block of the observation (see ``RMAEnv.obs_blocks``), before noise
    state/<field>        a state field (``rewardspec.state.FIELDS``) read from the backend
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Mapping, Sequence

import torch


def find_nonfinite(terms: Mapping[str, torch.Tensor], total: torch.Tensor, obs: torch.Tensor,
                   obs_blocks: Sequence[tuple[str, int]], state: Mapping[str, torch.Tensor]
                   ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Find the envs of one step whose rewards, observation or state hold a NaN or an infinity.

    ``terms``: reward term name -> (N,); ``total``: (N,) their sum; ``obs``: (N, D) with
    ``obs_blocks`` = ``[(name, width), ...]`` covering its D columns in order; ``state``: field ->
    (N, ...).  Returns ``valid`` (bool (N,), True where everything is finite) and ``counts``: for
    every name of the module docstring, a 0-d int64 tensor, the number of envs where it is not
    finite.  All on the input device; nothing is read back to the host.  About a dozen tensor ops
    whatever the number of names: everything is checked as one (N, columns) matrix.
    """
    num_envs = obs.shape[0]
    names = [f"term/{n}" for n in terms] + ["reward_sum"]
    parts = [*(t.reshape(num_envs, 1) for t in terms.values()), total.reshape(num_envs, 1)]
    widths = [1] * len(parts)
    for name, width in obs_blocks:
        if width:
            names.append(f"obs/{name}")
            widths.append(width)
    parts.append(obs)
    for name, value in state.items():
        names.append(f"state/{name}")
        parts.append(value.reshape(num_envs, -1))
        widths.append(parts[-1].shape[1])
    if sum(widths) != sum(p.shape[1] for p in parts):
        raise ValueError(f"obs_blocks cover {sum(w for _, w in obs_blocks)} columns, obs has {obs.shape[1]}")
    bad = ~torch.isfinite(torch.cat([p.float() for p in parts], dim=-1))  # (N, columns)
    # per env and name: bad columns of that name = difference of the running count at its two ends
    running = torch.nn.functional.pad(bad.cumsum(-1), (1, 0))  # (N, 1 + columns), running[:, 0] = 0
    ends = _segment_ends(tuple(widths), bad.device)  # (1 + names,) column offsets 0, w0, w0 + w1, ...
    at_ends = running.index_select(-1, ends)
    per_name = (at_ends[:, 1:] - at_ends[:, :-1]) > 0  # (N, names)
    num_terms = len(terms)
    # reward_sum is only blamed where every term is finite (else the term is the culprit)
    per_name[:, num_terms] &= ~per_name[:, :num_terms].any(-1)
    valid = ~per_name.any(-1) & torch.isfinite(total)
    return valid, dict(zip(names, per_name.sum(0).unbind(), strict=True))


@functools.lru_cache(maxsize=16)
def _segment_ends(widths: tuple[int, ...], device: torch.device) -> torch.Tensor:
    """Column offsets ``[0, w0, w0 + w1, ...]`` of consecutive names of ``widths`` on ``device`` (built once)."""
    return torch.tensor([0, *itertools.accumulate(widths)], dtype=torch.long).to(device)


class NonfiniteCounter:
    """Per-name counts of :func:`find_nonfinite` and the invalid env-steps of a window, on the device."""

    def __init__(self, device):
        self.device = device
        self.names: list[str] = []  # fixed by the first step (the env's terms, blocks and fields)
        self.reset()

    def reset(self) -> None:
        """Zero the window (start of an iteration)."""
        self.counts = torch.zeros(len(self.names), dtype=torch.long, device=self.device)
        self.invalid = torch.zeros((), dtype=torch.long, device=self.device)
        self.samples = 0  # env-steps in the window (a host int: known without reading the device)

    def add(self, valid: torch.Tensor, counts: Mapping[str, torch.Tensor]) -> None:
        """Accumulate one step: ``valid`` bool (N,) and the ``counts`` of :func:`find_nonfinite`."""
        if not self.names:
            self.names = list(counts)
            self.counts = torch.zeros(len(self.names), dtype=torch.long, device=self.device)
        self.counts += torch.stack([counts[n] for n in self.names])
        self.invalid += (~valid).sum()
        self.samples += int(valid.shape[0])

    def read(self) -> dict:
        """``nonfinite_total`` (env-steps invalid), ``samples``, ``by_name`` (counts > 0, largest first)."""
        values = torch.cat([self.invalid[None], self.counts]).tolist()  # the one host transfer
        by_name = {n: c for n, c in zip(self.names, values[1:], strict=True) if c}
        return {"nonfinite_total": values[0], "samples": self.samples,
                "by_name": dict(sorted(by_name.items(), key=lambda kv: -kv[1]))}
