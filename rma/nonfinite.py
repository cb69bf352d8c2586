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
    finite.  All on the input device; nothing is read back to the host.
    """
    num_envs = obs.shape[0]
    names: list[str] = []
    finite: list[torch.Tensor] = []  # per name, bool (N,): every entry of that env finite

    def add(name: str, x: torch.Tensor) -> None:
        names.append(name)
        finite.append(torch.isfinite(x).reshape(num_envs, -1).all(-1))

    for name, value in terms.items():
        add(f"term/{name}", value)
    terms_ok = torch.stack(finite, dim=-1).all(-1) if finite else torch.isfinite(total)
    names.append("reward_sum")
    finite.append(torch.isfinite(total) | ~terms_ok)  # blamed on the terms where one of them is not finite
    for (name, width), block in zip(obs_blocks, obs.split([w for _, w in obs_blocks], dim=-1), strict=True):
        if width:
            add(f"obs/{name}", block)
    for name, value in state.items():
        add(f"state/{name}", value)
    ok = torch.stack(finite, dim=-1)  # (N, names)
    valid = ok.all(-1)  # (the reward_sum entry is only relaxed where a term is already not finite)
    counts = (~ok).sum(0)  # (names,) int64
    return valid, dict(zip(names, counts.unbind(), strict=True))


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
