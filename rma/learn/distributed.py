"""Multi-process training (``torchrun --nproc-per-node N -m rma train ...``): NCCL on GPU, gloo on CPU.

Each rank runs its own envs with its own seed; PPO all-reduces gradients, the
KL and the normaliser moments (see :mod:`rma.learn.ppo`, :mod:`rma.learn.normalizer`), so
all ranks hold identical networks.  Rank 0 writes the run directory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass
class Dist:
    """This process's place in the job."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        """True on the rank that logs and writes checkpoints."""
        return self.rank == 0


def init(device: str) -> Dist:
    """Join the torchrun process group when launched by torchrun; a single process otherwise."""
    import torch

    if "RANK" not in os.environ or int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return Dist()
    backend = "nccl" if device.startswith("cuda") else "gloo"
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if backend == "nccl":
        torch.cuda.set_device(local_rank)
    torch.distributed.init_process_group(backend=backend)
    return Dist(torch.distributed.get_rank(), torch.distributed.get_world_size(), local_rank)


def rank_device(device: str, dist: Dist) -> str:
    """``cuda`` becomes ``cuda:<local_rank>`` under torchrun; other devices are unchanged."""
    if dist.world_size > 1 and device == "cuda":
        return f"cuda:{dist.local_rank}"
    return device


def broadcast_module(module, dist: Dist) -> None:
    """Copy rank 0's parameters and buffers to every rank (identical start)."""
    import torch

    if dist.world_size <= 1:
        return
    for tensor in list(module.parameters()) + list(module.buffers()):
        torch.distributed.broadcast(tensor.data, src=0)


def shutdown(dist: Dist) -> None:
    """Leave the process group."""
    import torch

    if dist.world_size > 1 and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
