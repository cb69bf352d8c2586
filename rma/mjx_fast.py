"""Host-sync-free episode resets for MJX on an accelerator.

The generic path of :class:`rma.env.RMAEnv` asks which envs ended
(``dones.nonzero()``, a device-to-host sync) and calls ``backend.reset(ids)``.
On a GPU that sync stalls the pipeline every step, so for MJX this module
resets by **mask** instead, through the backend's public pure handles
(``backend.functional()`` and ``backend.env_state``, see
``rewardspec/backends/mjx/backend.py``): the torch ``dones`` mask goes to JAX
by DLPack and one jitted ``reset(state, mask)`` re-spawns exactly those envs.
"""

from __future__ import annotations

import torch


class MaskReset:
    """``reset(mask)`` and ``write_spawn(levels)`` on an MJX backend, all on the device."""

    def __init__(self, backend):
        import jax

        reset_fn = backend.functional()[0]
        self.backend = backend
        self._reset = jax.jit(lambda state, mask: reset_fn(state, mask != 0))
        self._jax = jax

    @staticmethod
    def supported(backend, device: torch.device) -> bool:
        """True for an MJX backend on an accelerator (CPU keeps the simpler ids path)."""
        return getattr(backend, "name", "") == "mjx" and hasattr(backend, "functional") and device.type != "cpu"

    def _to_jax(self, x: torch.Tensor):
        return self._jax.dlpack.from_dlpack(x.contiguous())

    def reset(self, mask: torch.Tensor) -> None:
        """Re-spawn the envs where ``mask`` (bool (N,)) is true; the others are untouched."""
        self.backend.env_state = self._reset(self.backend.env_state, self._to_jax(mask.to(torch.int32)))

    def write_spawn(self, levels: torch.Tensor) -> None:
        """Set every env's spawn ring (long (N,)) without a host round trip."""
        import jax.numpy as jnp

        state = self.backend.env_state
        # a JAX-owned copy: the state is donated to the next step, which a torch-owned buffer cannot be
        levels = jnp.array(self._to_jax(levels.to(torch.int32)), copy=True)
        self.backend.env_state = state._replace(spawn_level=levels)
