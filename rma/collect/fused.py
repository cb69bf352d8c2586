"""MJX collection fused: the task layer and the MJX core in one jitted JAX program per step or per rollout.

:class:`FusedDriver` runs :func:`rewardspec.task.episode_step` over ``jax.numpy`` and the pure MJX
core (:class:`rewardspec.task.engines.MjxEngine`): physics, the compiled JAX reward and
terminations, auto-reset, commands, curriculum and observation are one XLA program that takes
the actions and returns one packed ``(N, K)`` buffer (the :class:`rma.collect.columns.Columns` layout, per-term
rewards included), handed to torch by DLPack (zero copy, no
host synchronisation).  The env-state carry is donated to the next call on accelerators.

:meth:`FusedDriver.rollout` goes further for PPO: ``num_steps`` policy steps under ``lax.scan``
with the teacher's forward pass inside (weights from torch each iteration, see
:func:`rma.collect.jax_nets.jax_policy_params`), returning one ``(T, N, K)`` buffer with what the PPO storage needs.
"""

from __future__ import annotations

import math

import torch

from rewardspec.task import StepOut, episode_reset, episode_step
from rewardspec.task.engines import MjxEngine
from rma.collect.columns import Columns, TaskView
from rma.collect.jax_nets import adaptation_forward, mlp_forward, normalise, policy_forward

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class FusedDriver:
    """The task over an MJX backend's pure core, one jitted call per policy step (see module doc)."""

    @staticmethod
    def supported(backend, device: torch.device) -> bool:
        """True for a functional (MJX) backend on an accelerator; the CPU keeps the step-by-step path."""
        from rewardspec.backends import is_functional

        return is_functional(backend) and torch.device(device).type != "cpu"

    def __init__(self, backend, task, device, seed: int):
        """``task``: the :class:`~rewardspec.task.Task` of ``backend.spec`` over its JAX target."""
        import jax
        import jax.numpy as jnp

        self.backend, self.device = backend, torch.device(device)
        self.jax, self.jnp = jax, jnp
        if task.compiled.target != "jax":
            raise ValueError(f"the fused driver runs a task over the JAX target, got {task.compiled.target!r}")
        self.task = task
        self.engine = MjxEngine(backend.core)
        self.factor_dim = int(backend.env_factors.shape[-1])
        self.columns = Columns(task, self.factor_dim)  # a step's rows
        self.acting = Columns(task, self.factor_dim, acting=True)  # a rollout's rows, the policy's blocks too
        self.num_envs = int(backend.num_envs)
        self._donate = backend.device.platform != "cpu"
        self._ep = None  # the EpisodeState, ours from reset() on: donated call after call
        self._factors = self._torch(backend.env_factors).clone()  # until the first reset
        self._key = jax.device_put(jax.random.PRNGKey(int(seed)), backend.device)
        _, u = self._uniform(jax.random.fold_in(self._key, 1))  # a side stream: the step draws stay as they were
        self._spawn = self.task.initial_spawn(jnp, u)  # the rings of the first reset
        self._packed = None
        donate = (0, 1) if self._donate else ()
        self._jit_step = jax.jit(self._step_fn, donate_argnums=donate)
        self._jit_reset = jax.jit(self._reset_fn, donate_argnums=(0, 1) if self._donate else ())
        self._rollouts: dict = {}

    # ------------------------------------------------------------------ pure functions
    def _uniform(self, key):
        key, sub = self.jax.random.split(key)
        return key, self.jax.random.uniform(sub, (self.num_envs, self.task.num_uniforms), self.jnp.float32)

    def _advance(self, ep, key, actions):
        key, u = self._uniform(key)
        ep, out = episode_step(self.task, self.jnp, self.engine, ep, actions, u)
        return ep, key, out

    def _step_fn(self, ep, key, actions):
        ep, key, out = self._advance(ep, key, actions)
        return ep, key, self.columns.pack(self.jnp, out, ep), self.columns.pack_counts(self.jnp, out)

    def _reset_fn(self, es, key, spawn):
        key, u = self._uniform(key)
        ep, obs, factors = episode_reset(self.task, self.jnp, self.engine, es, u, spawn)
        return ep, key, self.jnp.concatenate([obs, factors, ep.episode_length[:, None], ep.commands], axis=-1)

    # ------------------------------------------------------------------ torch side
    def _torch(self, x) -> torch.Tensor:
        return torch.from_dlpack(x).to(self.device)

    def _jax(self, t: torch.Tensor):
        return self.jax.dlpack.from_dlpack(t.detach().contiguous())

    def reset(self):
        """Every env fresh (from the backend's current state); ``(obs, factors)`` as torch views."""
        es = self.jax.tree_util.tree_map(self.jnp.copy, self.backend.env_state)
        spawn = self._spawn if self._ep is None else self._ep.spawn
        self._ep, self._key, packed = self._jit_reset(es, self._key, spawn)
        self.backend.env_state = self._ep.engine
        t = self._torch(packed)
        d, f = self.task.obs_dim, self.factor_dim
        self._view = TaskView(t[:, d + f], t[:, d + f + 1:])
        self._factors = t[:, d:d + f]
        self._last_obs = t[:, :d]
        return self._last_obs, self._factors

    def step(self, actions: torch.Tensor) -> StepOut:
        """One fused policy step for torch ``actions`` (N, 12)."""
        self._ep, self._key, packed, counts = self._jit_step(self._ep, self._key, self._jax(actions.float()))
        self.backend.env_state = self._ep.engine
        out, self._view, _ = self.columns.unpack(self._torch(packed), self._torch(counts))
        self._factors, self._last_obs = out.factors, out.obs
        return out

    def adopt_backend_state(self) -> None:
        """Continue from the backend's current state (after a test or tool edited it through the backend):
        the next step's ``last_dof_vel`` is the edited joint velocity; the other gait fields carry on."""
        self._ep = self._ep._replace(engine=self.jax.tree_util.tree_map(self.jnp.copy, self.backend.env_state),
                                     dof_vel=self.jnp.array(self.backend.state()["dof_vel"], copy=True))

    def ts_torch(self) -> TaskView:
        """Episode lengths and commands after the last step (torch views)."""
        return self._view

    def episode_sums(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every env's running episode sums so far: reward (N,) and per term (N, T) (torch copies)."""
        return self._torch(self._ep.episode_reward).clone(), self._torch(self._ep.episode_terms).clone()

    def factors(self) -> torch.Tensor:
        """Env factors after the last step."""
        return self._factors

    def state(self) -> dict:
        """The canonical state after the last step, the task's gait fields included (torch copies)."""
        full = self.task.full_state(self.backend.state(), self._ep)
        return {k: self._torch(v).clone() for k, v in full.items()}

    @property
    def spawn(self) -> torch.Tensor:
        """Every env's ring for its next reset, float32 (N,) (a torch copy of the episode state's JAX rings)."""
        return self._torch(self._spawn if self._ep is None else self._ep.spawn).clone()

    def write_spawn(self, levels: torch.Tensor) -> None:
        """Set every env's ring for its next reset without a host round trip."""
        rings = self.jnp.array(self._jax(levels.float()), copy=True)  # JAX-owned: the state is donated
        if self._ep is None:
            self._spawn = rings
        else:
            self._ep = self._ep._replace(spawn=rings)

    def rng_state(self):
        """The JAX key as a uint32 tensor (for checkpoints)."""
        import numpy as np

        return torch.from_numpy(np.asarray(self.jax.random.key_data(self._key)).copy())

    def set_rng_state(self, state) -> None:
        """Restore :meth:`rng_state` output."""
        import numpy as np

        arr = np.asarray(state.cpu().numpy() if hasattr(state, "cpu") else state, dtype=np.uint32)
        if arr.shape != (2,):
            raise ValueError("not a JAX key")
        self._key = self.jax.device_put(self.jnp.asarray(arr), self.backend.device)

    # ------------------------------------------------------------------ whole rollouts
    def rollout(self, params, num_steps: int, activation: str = "elu", clip: float = 1e30):
        """``num_steps`` policy steps with the teacher inside; returns torch views.

        ``params`` from :func:`rma.collect.jax_nets.jax_policy_params`; ``activation`` and the normalisers'
        ``clip`` are static.
        Returns ``(out, acted, last_obs, last_factors)``:
        ``out`` a :class:`StepOut` of ``(T, N, ...)`` views, ``acted`` a dict of ``actions``, ``log_prob``,
        ``value``, ``mu`` ``(T, N, ...)`` computed inside the program.
        """
        fn = self._rollouts.get((num_steps, activation, clip))
        if fn is None:
            fn = self.jax.jit(lambda c, p: self._rollout_fn(c, p, num_steps, activation, clip),
                              donate_argnums=(0,) if self._donate else ())
            self._rollouts[(num_steps, activation, clip)] = fn
        own = self.jnp.array  # JAX-owned copies: the carry is donated, a torch-owned buffer cannot be
        carry = (self._ep, self._key, own(self._jax(self._last_obs)), own(self._jax(self._factors)))
        (self._ep, self._key, last_obs, last_factors), ys, counts = fn(carry, params)
        self.backend.env_state = self._ep.engine
        out, view, acted = self.acting.unpack(self._torch(ys), self._torch(counts))
        self._view = TaskView(view.episode_length[-1], view.commands[-1])  # after the rollout's last step
        last_obs, self._factors = self._torch(last_obs), self._torch(last_factors)
        self._last_obs = last_obs
        return out, acted, last_obs, self._factors

    def _rollout_fn(self, carry, params, num_steps: int, activation: str, clip: float):
        jax, jnp = self.jax, self.jnp

        def one(c, _):
            ep, key, obs, factors = c
            key, k_act = jax.random.split(key)
            mean, value = policy_forward(jnp, params, obs, factors, activation, clip)
            std = params["std"]
            eps = jax.random.normal(k_act, mean.shape, jnp.float32)
            actions = mean + std * eps  # a ~ N(mu, sigma)
            log_prob = jnp.sum(-0.5 * eps * eps - jnp.log(std) - _LOG_SQRT_2PI, axis=-1)  # log N(a; mu, sigma)
            ep, key, out = self._advance(ep, key, actions)
            acted = {"actions": actions, "log_prob": log_prob, "value": value, "mu": mean}
            rows = self.acting.pack(jnp, out, ep, acted)
            return (ep, key, out.obs, out.factors), (rows, self.acting.pack_counts(jnp, out))

        carry, (ys, counts) = jax.lax.scan(one, carry, None, length=num_steps)
        return carry, ys, counts

    def student_rollout(self, params, history, num_steps: int, strides: tuple[int, ...], activation: str = "elu",
                        clip: float = 1e30):
        """``num_steps`` policy steps with the RMA student inside; returns torch views.

        ``params``: :func:`rma.collect.jax_nets.jax_policy_params` with ``"adaptation"`` set to
        :func:`rma.collect.jax_nets.jax_adaptation_params`'s weights (``strides`` its strides); ``history`` the
        raw ``(N, H, D)`` observation history, oldest first.  Each step the student drives:
        ``z_hat = phi(history)``, ``a = pi(x, z_hat)`` (the mean: the student does not explore); an ended
        episode's history is emptied before its first observation enters, as :class:`rma.collect.env.RMAEnv`
        does.  Returns ``(out, histories, factors, last_history)``: ``out`` a :class:`StepOut` of ``(T, N, ...)``
        views, ``histories`` ``(T, N, H, D)`` and ``factors`` ``(T, N, F)`` (raw) that each action was taken
        from, and the history after the last step.
        """
        static = (num_steps, strides, activation, clip)
        fn = self._rollouts.get(("student", *static))
        if fn is None:
            fn = self.jax.jit(lambda c, p: self._student_rollout_fn(c, p, *static),
                              donate_argnums=(0,) if self._donate else ())
            self._rollouts[("student", *static)] = fn
        own = self.jnp.array  # JAX-owned copies: the carry is donated, a torch-owned buffer cannot be
        carry = (self._ep, self._key, own(self._jax(self._last_obs)), own(self._jax(self._factors)),
                 own(self._jax(history)))
        (self._ep, self._key, last_obs, last_factors, last_history), ys, counts, hists, facs = fn(carry, params)
        self.backend.env_state = self._ep.engine
        out, view, _ = self.columns.unpack(self._torch(ys), self._torch(counts))
        self._view = TaskView(view.episode_length[-1], view.commands[-1])
        self._last_obs, self._factors = self._torch(last_obs), self._torch(last_factors)
        return out, self._torch(hists), self._torch(facs), self._torch(last_history)

    def _student_rollout_fn(self, carry, params, num_steps: int, strides, activation: str, clip: float):
        jax, jnp = self.jax, self.jnp

        def one(c, _):
            ep, key, obs, factors, history = c
            history_n, obs_n = normalise(jnp, history, params["obs"], clip), normalise(jnp, obs, params["obs"], clip)
            z_hat = adaptation_forward(jnp, params["adaptation"], history_n, strides)
            actions = mlp_forward(jnp, params["actor"], jnp.concatenate([obs_n, z_hat], -1),
                                  activation)  # the student drives pi with its own z_hat
            ep, key, out = self._advance(ep, key, actions)
            kept = jnp.where(out.done[:, None, None], 0.0, history)  # a new episode starts with an empty history
            nxt = jnp.concatenate([kept[:, 1:], out.obs[:, None]], axis=1)  # newest last
            rows, counts = self.columns.pack(jnp, out, ep), self.columns.pack_counts(jnp, out)
            return (ep, key, out.obs, out.factors, nxt), (rows, counts, history, factors)

        carry, (ys, counts, hists, facs) = jax.lax.scan(one, carry, None, length=num_steps)
        return carry, ys, counts, hists, facs
