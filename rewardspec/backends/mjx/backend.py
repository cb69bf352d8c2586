"""The stateful MJX backend: the backend interface of ``docs/architecture.md`` §4 over the pure core.

It holds one batched :class:`~rewardspec.backends.mjx.core.MjxEnvState` and the
jitted core functions: ``reset(env_ids)`` and the ``set_*_state`` calls go through a
boolean mask, so different env ids never recompile.  The step, observe, set and
host-reset programs depend only on the physics (terrain, control, randomisation ranges,
default pose, solver overrides, device), not on the init noise, so every
backend of one physics in a process shares them (:func:`_physics_jits`): a second
backend of the same shapes compiles only its own ``init``.  ``state()`` returns JAX
arrays (hand them to torch with ``rewardspec.backends.to_torch``).  A trainer that wants one fused jit takes
``backend.functional()`` and ``backend.env_state`` instead.
"""

from __future__ import annotations

import numpy as np

from rewardspec import limits
from rewardspec.backends import BackendError, _common
from rewardspec.backends.mjx import model as mjx_model
from rewardspec.backends.mjx.core import MjxCore, MjxEnvState
from rewardspec.robot import a1
from rewardspec.state import NUM_JOINTS

_JITS: dict = {}
"""Physics key -> the jitted functions of :func:`_physics_jits` (the last :data:`_JITS_KEPT` keys)."""
_JITS_KEPT = 4


def _physics_jits(core: MjxCore, key: tuple, donate: tuple, options: dict | None) -> dict:
    """The jitted ``step``, ``apply_reset``, ``set_q`` and ``observe`` of ``core``, shared by equal ``key``s.

    ``key`` names everything these functions read (terrain, control, randomisation, default pose, solver
    overrides, device, env count, compiler ``options``); two cores with equal keys compute the same functions,
    so the first one's compiled programs serve both.
    """
    import jax

    if key not in _JITS:
        while len(_JITS) >= _JITS_KEPT:
            _JITS.pop(next(iter(_JITS)))  # the oldest
        _JITS[key] = {
            "step": jax.jit(core.step, donate_argnums=donate, compiler_options=options),
            "apply_reset": jax.jit(core.apply_reset, donate_argnums=donate, compiler_options=options),
            "set_q": jax.jit(core.set_q, donate_argnums=donate, compiler_options=options),
            "observe": jax.jit(core.observe, compiler_options=options),
        }
    return _JITS[key]


def resolve_device(device):
    """``None`` (JAX's default), a ``jax.Device``, or a string ``"cpu"``, ``"gpu"``, ``"cuda"``, ``"cuda:1"``."""
    import jax

    if device is None or isinstance(device, jax.Device):
        return device or jax.devices()[0]
    name, _, index = str(device).partition(":")
    platform = {"cuda": "gpu", "gpu": "gpu", "cpu": "cpu"}.get(name)
    if platform is None:
        raise BackendError(f"mjx: unknown device {device!r}; use cpu, gpu, cuda or cuda:N")
    try:
        devices = jax.devices(platform)
    except RuntimeError:
        raise BackendError(f"mjx: no JAX {platform} device available for device={device!r}") from None
    i = int(index or 0)
    if not 0 <= i < len(devices):
        raise BackendError(f"mjx: device={device!r} but JAX sees {len(devices)} {platform} device(s)")
    return devices[i]


SAMPLERS = ("auto", "numpy", "jax")
"""Reset samplers; ``auto`` is ``numpy`` on the CPU (cross-backend equal draws) and ``jax`` on accelerators."""


class MjxBackend:
    """Batched A1 on MJX: ``num_envs`` independent worlds stepped by one jitted function."""

    name = "mjx"

    def __init__(
        self,
        spec,
        num_envs: int,
        seed: int = 0,
        device=None,
        *,
        sampler: str = "auto",
        solver_iterations: int | None = None,
        ls_iterations: int | None = None,
        fast_compile: bool = False,
    ):
        """``fast_compile``: XLA backend optimisation level 0 for every program, about half the compile time
        for slower programs and float32 rounding of its own (short checks: ``rewardspec consistency``)."""
        import jax

        try:
            limits.check_spec(spec)
        except ValueError as e:
            raise BackendError(f"mjx: {e}") from None
        self.spec, self.num_envs = spec, int(num_envs)
        self.device = resolve_device(device)
        if sampler not in SAMPLERS:
            raise BackendError(f"mjx: sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
        self.sampler = ("numpy" if self.device.platform == "cpu" else "jax") if sampler == "auto" else sampler
        mj_model = mjx_model.build_mj_model(spec, solver_iterations=solver_iterations, ls_iterations=ls_iterations)
        self.layout = mjx_model.layout(mj_model)
        with jax.default_device(self.device):
            self.core = MjxCore(spec, mj_model, mjx_model.put_model(mj_model, self.device), self.layout)
        self.mj_model = mj_model
        self._rng = np.random.default_rng(seed)
        donate = (0,) if self.device.platform != "cpu" else ()  # CPU XLA cannot donate buffers
        options = {"xla_backend_optimization_level": 0} if fast_compile else None
        # everything the shared programs close over: the model (terrain, control, solver), how env factors
        # batch it (randomization: a trivial one shares one model), the default pose, the batch and device
        physics = (repr(spec.terrain), repr(spec.control), repr(spec.randomization),
                   tuple(a1.default_dof_pos(spec.init).tolist()), solver_iterations, ls_iterations, str(self.device),
                   self.num_envs, fast_compile)
        jits = _physics_jits(self.core, physics, donate, options)
        self.jit_step = jits["step"]
        """Pure ``(MjxEnvState, actions (N, 12)) -> (MjxEnvState, exploded (N,))``, jitted.

        Pass actions placed with ``jax.device_put(a, backend.device)`` (or DLPack from
        torch): an uncommitted array compiles a second executable."""
        # these two draw with the spec's init noise and randomisation: this backend's own
        self._jit_init = jax.jit(self.core.init, compiler_options=options)
        self._jit_reset = jax.jit(self.core.reset, donate_argnums=donate, compiler_options=options)
        self._jit_apply_reset, self._jit_set_q, self._jit_observe = jits["apply_reset"], jits["set_q"], jits["observe"]
        # the draw order of torch_mujoco (per reset: factors, init), so equal seeds draw equal states
        key = jax.device_put(jax.random.PRNGKey(seed), self.device)
        self._state = self._jit_init(key, jax.device_put(np.zeros(self.num_envs, np.float32), self.device))
        self._obs = None
        self.reset()

    # ------------------------------------------------------------------ pure handles
    def functional(self):
        """``(reset_fn(state, mask), step_fn(state, actions), observe_fn(state))`` — pure, un-jitted."""
        return self.core.functional()

    @property
    def env_state(self) -> MjxEnvState:
        """The batched pure state (a pytree); assign a new one after stepping it functionally.

        On accelerators the backend's own calls donate this state's buffers:
        ``jax.tree_util.tree_map(jnp.copy, ...)`` it if you keep it across calls.
        """
        return self._state

    @env_state.setter
    def env_state(self, value: MjxEnvState) -> None:
        self._state, self._obs = value, None

    # ------------------------------------------------------------------ interface
    @property
    def env_factors(self):
        """``(N, 19)`` float32 JAX array, layout :data:`rewardspec.state.ENV_FACTOR_NAMES`."""
        return self._state.env_factors

    def reset(self, env_ids=None, spawn_level=None) -> None:
        """Re-spawn ``env_ids`` (all if None) on rings ``spawn_level`` (one per env id, or one for all; 0 if None):
        new env factors, init state + noise.

        ``sampler="numpy"``: ``_common``'s numpy draws, seeded like the other
        backends (equal seeds, equal draws), sent to the device.  ``"jax"``: the
        same distributions drawn inside one jitted call from each env's key (no
        host round trip; what a GPU trainer wants).
        """
        import jax

        try:
            ids, levels = _common.reset_rings(self._ids(env_ids, unique=False), spawn_level, self.spec.terrain)
        except ValueError as exc:
            raise BackendError(f"mjx: {exc}") from None
        if ids.size == 0:
            return
        if self.sampler == "jax":
            rings = np.zeros(self.num_envs, np.float32)
            rings[ids] = levels
            self._state = self._jit_reset(self._state, self._mask(ids), jax.device_put(rings, self.device))
            self._obs = None
            return
        spec = self.spec
        factors = np.array(self._state.env_factors)
        factors[ids] = _common.sample_env_factors(self._rng, spec.randomization, spec.terrain, len(ids))
        init = _common.sample_init_state(self._rng, spec.init, spec.terrain, levels)
        qpos, qvel = self._host_q()
        self._fill_root(qpos, qvel, ids, init.pos, init.quat, init.lin_vel, init.ang_vel)
        qpos[np.ix_(ids, self.layout.qpos_idx)] = init.dof_pos
        qvel[np.ix_(ids, self.layout.qvel_idx)] = init.dof_vel
        mask = self._mask(ids)
        self._state = self._jit_apply_reset(self._state, mask, qpos, qvel, factors.astype(np.float32))
        self._obs = None

    def step(self, actions):
        """Apply ``(N, 12)`` actions (JAX, numpy or torch) for ``decimation`` physics steps.

        Returns the exploded mask, a bool ``(N,)`` JAX array (the envs stay as they are until reset)."""
        a = self._actions(actions)
        self._state, exploded = self.jit_step(self._state, a)
        self._obs = None
        return exploded

    def state(self) -> dict:
        """Every engine field (``state.ENGINE_FIELDS``), float32 JAX, env axis first (cached until the next change)."""
        if self._obs is None:
            self._obs = self._jit_observe(self._state)
        return self._obs

    def set_root_state(self, pos, quat_wxyz, lin_vel_world, ang_vel_world, env_ids=None) -> None:
        """Place trunks (``pos`` relative to the env origin, world-frame velocities) of ``env_ids`` (all if None)."""
        ids = self._ids(env_ids)
        n = len(ids)
        pos, quat = self._arg(pos, (n, 3), "pos"), self._arg(quat_wxyz, (n, 4), "quat_wxyz")
        lin, ang = self._arg(lin_vel_world, (n, 3), "lin_vel_world"), self._arg(ang_vel_world, (n, 3), "ang_vel_world")
        norms = np.linalg.norm(quat, axis=1)
        if not (norms > 1e-9).all():
            raise BackendError("mjx: set_root_state got a zero quaternion")
        qpos, qvel = self._host_q()
        self._fill_root(qpos, qvel, ids, pos, quat / norms[:, None], lin, ang)
        self._set_q(ids, qpos, qvel)

    def set_dof_state(self, pos, vel, env_ids=None) -> None:
        """Set joint positions/velocities ``(n, 12)`` (canonical order) of ``env_ids`` (all if None)."""
        ids = self._ids(env_ids)
        pos, vel = self._arg(pos, (len(ids), NUM_JOINTS), "pos"), self._arg(vel, (len(ids), NUM_JOINTS), "vel")
        qpos, qvel = self._host_q()
        qpos[np.ix_(ids, self.layout.qpos_idx)] = pos
        qvel[np.ix_(ids, self.layout.qvel_idx)] = vel
        self._set_q(ids, qpos, qvel)

    def set_base_xy_velocity(self, vel_xy, env_ids=None) -> None:
        """Set the trunk's world xy velocity ``(n, 2)`` of ``env_ids`` (all if None): a push."""
        ids = self._ids(env_ids)
        vel_xy = self._arg(vel_xy, (len(ids), 2), "vel_xy")
        qpos, qvel = self._host_q()
        qvel[ids, self.layout.root_v : self.layout.root_v + 2] = vel_xy
        self._set_q(ids, qpos, qvel)

    def qpos(self) -> np.ndarray:
        """``(N, 19)`` float64 numpy in MuJoCo layout (free joint pos, quat wxyz, joints in model order)."""
        return np.asarray(self._state.data.qpos, dtype=np.float64)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _host(x) -> np.ndarray:
        if hasattr(x, "detach"):  # torch
            x = x.detach().cpu().numpy()
        return np.asarray(x)

    def _arg(self, x, shape, what: str) -> np.ndarray:
        a = np.asarray(self._host(x), dtype=np.float64)
        if a.shape != shape:
            raise BackendError(f"mjx: {what} must have shape {shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise BackendError(f"mjx: {what} contains non-finite values")
        return a

    def _ids(self, env_ids, unique: bool = True) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.num_envs)
        ids = np.asarray(self._host(env_ids), dtype=np.int64).reshape(-1)
        ids = np.unique(ids) if unique else ids
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise BackendError(f"mjx: env_ids must lie in [0, {self.num_envs}), got {ids.tolist()}")
        return ids

    def _mask(self, ids) -> np.ndarray:
        mask = np.zeros(self.num_envs, bool)
        mask[ids] = True
        return mask

    def _host_q(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._state.data.qpos, np.float64), np.array(self._state.data.qvel, np.float64)

    def _fill_root(self, qpos, qvel, ids, pos, quat, lin_world, ang_world) -> None:
        q, v = self.layout.root_q, self.layout.root_v
        qpos[ids, q : q + 3] = pos
        qpos[ids, q + 3 : q + 7] = quat
        qvel[ids, v : v + 3] = lin_world
        qvel[ids, v + 3 : v + 6] = _common.world_to_body(np, quat, ang_world)  # free joint: body-frame omega

    def _set_q(self, ids, qpos, qvel) -> None:
        if ids.size:
            mask = self._mask(ids)
            self._state = self._jit_set_q(self._state, mask, qpos.astype(np.float32), qvel.astype(np.float32))
            self._obs = None

    def _actions(self, actions):
        import jax
        import jax.numpy as jnp

        if hasattr(actions, "__dlpack__") and hasattr(actions, "detach"):  # torch: zero-copy on the same device
            actions = jax.dlpack.from_dlpack(actions.detach().contiguous())
        a = jnp.asarray(actions, jnp.float32)
        if a.shape != (self.num_envs, NUM_JOINTS):
            raise BackendError(f"mjx: actions must have shape ({self.num_envs}, {NUM_JOINTS}), got {a.shape}")
        return jax.device_put(a, self.device)  # committed, as DLPack arrays are: one jit_step executable

