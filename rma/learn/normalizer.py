"""Running observation normalisation (rsl_rl's EmpiricalNormalization, DDP-aware)."""

from __future__ import annotations

import torch
from torch import nn


class RunningNormalizer(nn.Module):
    """``(x - mean) / (std + eps)`` with mean/var tracked over every batch seen in training.

    Buffers (``mean``, ``var``, ``count``) live in the state dict, so checkpoints
    carry them.  Under DDP the batch moments are all-reduced first, so every rank
    keeps identical statistics.
    """

    def __init__(self, dim: int, eps: float = 1e-2, clip: float | None = None):
        super().__init__()
        self.eps = eps
        self.clip = clip
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise ``x`` (..., dim) with the current statistics (no update)."""
        y = (x - self.mean) / (self.var.sqrt() + self.eps)
        return y if self.clip is None else y.clamp(-self.clip, self.clip)

    @torch.no_grad()
    def update(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Merge the moments of the batch ``x`` (rows are samples) into the running statistics.

        Rows that hold a NaN or an infinity, or where ``mask`` (bool, one per row) is False, are
        left out; a batch with no row left changes nothing.  No host sync.
        """
        x = x.reshape(-1, x.shape[-1]).to(self.mean.dtype)
        keep = torch.isfinite(x).all(-1)
        if mask is not None:
            keep &= mask.reshape(-1)
        x = torch.where(keep[:, None], x, 0.0)
        # batch moments: n, sum(x), sum(x^2), all-reduced over ranks under DDP
        moments = torch.cat([keep.sum()[None].to(x.dtype), x.sum(0), (x * x).sum(0)])
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.all_reduce(moments)
        n_b = moments[0].double()
        kept = moments[0].clamp_min(1.0)  # an empty batch: zero moments, weight 0 below
        mean_b = moments[1 : 1 + x.shape[1]] / kept  # batch mean
        var_b = (moments[1 + x.shape[1] :] / kept - mean_b * mean_b).clamp_min(0.0)  # batch variance
        total = self.count + n_b  # merged count
        w_b = (n_b / total.clamp_min(1.0)).to(self.mean.dtype)  # weight of the batch in the merged mean
        delta = mean_b - self.mean
        self.mean += w_b * delta  # merged mean (parallel-variance formula)
        # merged variance: weighted variances plus the spread of the two means
        self.var.copy_((1 - w_b) * self.var + w_b * var_b + w_b * (1 - w_b) * delta * delta)
        self.count.copy_(total)
