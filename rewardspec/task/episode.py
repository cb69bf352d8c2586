"""What an episode means, written once over an array namespace ``xp`` (``torch`` or ``jax.numpy``).

One policy step of a batch of envs (:func:`episode_step`)::

    engine.push(due, U(+-push_vel))          legged_gym pushes: every push_interval_s, the trunk's world xy velocity
    exploded = engine.step(actions)          physics (the backend clips the actions, in one place)
    state = engine.state() + gait            the engine's state (rewardspec.state.ENGINE_FIELDS), plus the
                                             gait fields the task carries (rewardspec.task.gait)
    reward = sum(scaled terms) * dt          legged_gym: a scale is a rate per second
    done = terminated | timed_out | invalid  terminations of the spec | episode_s reached | below
    invalid = exploded or non-finite         reward or observation: such envs are reset, counted once as an
                                             ended episode (neither a fall nor a time-out: no bootstrap),
                                             and their sample is masked
    spawn = curriculum(spawn, ...)           stairs: promote / demote the ring each ended env spawns on
    engine.reset(done | invalid, spawn)      auto-reset on those rings (fresh env factors and initial state)
    commands: redrawn at reset and every resample_s
    obs = observe(state after reset)         the spec's observation (layout, scales, noise)

Everything random comes in as uniform draws ``u`` in [0, 1) (:attr:`Task.num_uniforms` per env
and step), so that a torch driver (``torch.rand``) and a JAX driver (``jax.random.uniform``) run
the very same arithmetic.  The engine is any object with the functional interface of
:class:`Engine`; :mod:`rewardspec.task.engines` adapts stateful backends and the pure MJX core.

Every memory of an episode is one :class:`EpisodeState` of one array type (torch tensors on the
torch path, JAX arrays on the JAX path, the engine's own state included): the spawn rings stay
float32 arrays of that type through reset, step and curriculum, never copied to the host.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

from rewardspec.robot.kinematics import const
from rewardspec.state import NUM_JOINTS
from rewardspec.task.gait import Gait, advance_gait, gait_fields, gait_reset, restart_gait


class Engine(Protocol):
    """A simulator as the task layer drives it: pure functions of an engine state ``es``."""

    def step(self, es: Any, actions: Any) -> tuple: ...  # noqa: D102 - one policy step: (es, exploded (N,) bool)

    def push(self, es: Any, mask: Any, vel_xy: Any) -> Any: ...  # noqa: D102 - trunk world xy velocity := vel_xy where mask

    def state(self, es: Any) -> dict: ...  # noqa: D102 - every rewardspec.state.ENGINE_FIELDS entry, (N, ...)

    def reset(self, es: Any, mask: Any, spawn: Any) -> Any: ...  # noqa: D102 - fresh envs where mask, on rings spawn (N,)

    def env_factors(self, es: Any) -> Any: ...  # noqa: D102 - (N, 19) float32 privileged factors


class EpisodeState(NamedTuple):
    """Everything an episode remembers, per env: the one state of the task layer (a pytree of one array type).

    ``engine`` is the engine's own state (the pure :class:`~rewardspec.backends.mjx.core.MjxEnvState` on the
    JAX path; None for a stateful backend, which holds it itself); every other leaf is float32 with the env
    axis first.
    """

    engine: Any  # the engine state es (or None: a stateful backend)
    commands: Any  # (N, C) current commands
    episode_length: Any  # (N,) policy steps since the last reset
    time_limit: Any  # (N,) the episode times out when episode_length reaches it (max_episode_length but see Task)
    episode_reward: Any  # (N,) sum of reward * dt so far
    episode_terms: Any  # (N, T) per-term sums of term * dt so far
    episode_max_level: Any  # (N,) highest terrain level reached this episode
    bad_obs: Any  # (N,) 1.0 where the last observation was non-finite: reset at the next step
    gait: Gait  # (N, ...) foot air time / first contact, last_dof_vel, last_actions (episode_time: length * dt)
    dof_vel: Any  # (N, 12) joint velocities after the last step's resets: the next step's last_dof_vel
    actions: Any  # (N, 12) clipped actions after the last step's resets (0 where reset): the next last_actions
    spawn: Any  # (N,) the curriculum ring each env spawns on at its next reset (whole numbers, float32)


class StepOut(NamedTuple):
    """What one policy step yields (every leaf ``(N, ...)``; episode sums are those of envs that ended)."""

    obs: Any  # (N, D) observation after resets (raw, noise added)
    factors: Any  # (N, 19) env factors after resets
    reward: Any  # (N,) sum of scaled terms * dt (0 where invalid)
    done: Any  # (N,) bool: the episode ended (termination, time-out, or invalid)
    time_out: Any  # (N,) bool: ended by the time limit only (PPO bootstraps these)
    terminated: Any  # (N,) bool: ended by a spec termination (a fall)
    invalid: Any  # (N,) bool: exploded, or non-finite reward or observation; this sample is masked
    exploded: Any  # (N,) bool: the engine's state went non-finite or ran away (EXPLODE_QVEL) in this step
    ep_reward: Any  # (N,) the ended episode's reward sum (0 where not done)
    ep_length: Any  # (N,) the ended episode's length in steps (0 where not done)
    ep_terms: Any  # (N, T) the ended episode's per-term sums (0 where not done)
    terms: Any  # (N, T) this step's scaled reward terms (before * dt; 0 where non-finite)
    speed: Any  # (N,) forward speed (the spec's metrics.forward_speed)
    track_error: Any  # (N,) |forward_speed - metrics.tracking| (0 when the spec tracks nothing)
    level: Any  # (N,) terrain level
    height_interval: Any  # (N,) stair height
    bad_terms: Any  # (T,) envs whose reward term went non-finite this step
    bad_obs_columns: Any  # (D,) envs whose observation column went non-finite this step
    fall_cause: Any  # (N, 4 + K) where terminated: one-hot tip axis (FALL_AXES), then each termination that fired


FALL_AXES = ("x", "y", "z", "untilted")
"""How a fall is classified: the body axis the trunk tipped about (the dominant component of the rotation from
the spec's initial orientation to the fall's, read from gravity in the body frame), or ``untilted`` when it is
within ``UNTILTED_DEG`` of upright (it went down, or another termination fired, without tipping)."""
UNTILTED_DEG = 30.0


def upright_gravity(spec) -> tuple[float, float, float]:
    """Gravity's direction in the body frame at the spec's initial orientation (``init.base_quat_wxyz``)."""
    q = spec.init.base_quat_wxyz
    n = math.sqrt(sum(c * c for c in q))
    w, x, y, z = (c / n for c in q)
    # third row of the rotation matrix body->world is world z in body coordinates; gravity is its negative
    zb = (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
    return tuple(-c for c in zb)


class Task:
    """An episode of one compiled spec: constants only (pure functions, no state).

    ``compiled`` is a :class:`rewardspec.Compiled` of the same target as ``xp``;
    ``obs_noise`` scales the spec's observation noise (0 turns it off);
    ``curriculum`` enables the stairs curriculum where the terrain has one;
    ``random_first_episode`` makes the first episode of each env (the one :func:`episode_reset` starts) time out
    at a uniform whole step in ``[1, max_episode_length]`` instead of ``max_episode_length`` (legged_gym's
    ``init_at_random_ep_len``): envs that start together then time out apart, and every later episode runs the
    full ``episode_s``.  Its clocks (gait, pushes, command resampling) still start at 0; only the limit moves.
    The observation and the metrics are the spec's (``Compiled.observe``, ``Compiled.metrics``).
    """

    def __init__(self, compiled, *, obs_noise: float = 0.0, curriculum: bool = True, promote_levels: int = 2,
                 random_first_episode: bool = False):
        spec = compiled.spec
        self.compiled, self.spec = compiled, spec
        self.dt = float(spec.control.dt)
        self.max_episode_length = float(math.ceil(spec.episode_s / self.dt))
        self.command_names = list(spec.commands)
        self.term_names = [n for n, t in spec.rewards.items() if t.scale != 0]  # compiled terms only
        self.command_ranges = [tuple(map(float, spec.commands[c].range)) for c in self.command_names]
        self.resample_steps = [float(max(1, round(spec.commands[c].resample_s / self.dt))) for c in self.command_names]
        terrain = spec.terrain
        self.curriculum = bool(curriculum and terrain.type == "pit_stairs" and terrain.curriculum)
        self.num_levels = int(terrain.num_levels) if terrain.type == "pit_stairs" else 0
        self.max_init_level = int(terrain.max_init_level) if terrain.type == "pit_stairs" else 0
        self.promote_levels = int(promote_levels)
        self.random_first_episode = bool(random_first_episode)
        self.tracks = "tracking" in spec.metrics  # forward_speed is held against a commanded value
        self.termination_names = list(spec.terminations)
        self.gravity_upright = upright_gravity(spec)
        self.obs_layout = tuple(compiled.observation_layout)  # ((name, size, scale, noise), ...)
        self.obs_dim = sum(size for _, size, _, _ in self.obs_layout)
        self.obs_noise = [float(obs_noise) * a for a in compiled.observation_noise]  # uniform +- amplitude, (D,)
        rand = spec.randomization
        pushes = rand.push_interval_s > 0 and rand.push_vel > 0
        self.push_steps = float(max(1, round(rand.push_interval_s / self.dt))) if pushes else 0.0  # 0: no pushes
        self.push_vel = float(rand.push_vel)
        nc = len(self.command_names)
        # uniform draws per env and step: commands at reset, commands at resample, obs noise, curriculum ring,
        # the push's xy velocity (only when the spec pushes, so that other specs keep their draws), and the first
        # episode's time limit (only with random_first_episode)
        widths = {"reset": nc, "resample": nc, "noise": self.obs_dim, "ring": 1, "push": 2 if pushes else 0,
                  "first_limit": 1 if self.random_first_episode else 0}
        self._slices, self.num_uniforms = {}, 0
        for what, width in widths.items():
            self._slices[what] = (self.num_uniforms, self.num_uniforms + width)
            self.num_uniforms += width

    # ------------------------------------------------------------------ pieces
    def draws(self, u, what: str):
        """The columns of the per-step uniforms ``u`` (N, num_uniforms) that ``what`` consumes."""
        lo, hi = self._slices[what]
        return u[:, lo:hi]

    def draw_commands(self, xp, u):
        """Commands uniform in their ranges from uniforms ``u`` (N, C)."""
        if not self.command_names:
            return u
        lo = const(xp, u, [r[0] for r in self.command_ranges])
        hi = const(xp, u, [r[1] for r in self.command_ranges])
        return lo + u * (hi - lo)

    def initial_spawn(self, xp, u):
        """The rings of the first reset (N,) float32: uniform whole numbers in ``[0, terrain.max_init_level]``
        (0 on a plane), from the ring column of ``u`` (N, num_uniforms)."""
        return xp.floor(self.draws(u, "ring")[:, 0] * (self.max_init_level + 1.0))

    def first_time_limit(self, xp, u, like):
        """The time limits (N,) of the first episodes: ``max_episode_length``, or with ``random_first_episode`` a
        uniform whole step in ``[1, max_episode_length]`` from the first_limit column of ``u``."""
        if not self.random_first_episode:
            return like * 0.0 + self.max_episode_length
        return xp.floor(self.draws(u, "first_limit")[:, 0] * self.max_episode_length) + 1.0

    def initial(self, xp, u, like, dof_vel=None, engine=None, spawn=None):
        """An :class:`EpisodeState` of first episodes (no actions yet); ``u`` (N, num_uniforms), ``like`` any (N,)
        float array, ``dof_vel`` (N, 12) the fresh envs' joint velocities (default 0), ``engine`` their engine
        state, ``spawn`` (N,) their rings (default 0)."""
        zero = like * 0.0
        if dof_vel is None:
            dof_vel = zero[:, None] + const(xp, zero, [0.0] * NUM_JOINTS)
        return EpisodeState(
            engine=engine,
            commands=self.draw_commands(xp, self.draws(u, "reset")),
            episode_length=zero,
            time_limit=self.first_time_limit(xp, u, zero),
            episode_reward=zero,
            episode_terms=xp.stack([zero] * len(self.term_names), axis=-1) if self.term_names else zero[:, None][:, :0],
            episode_max_level=zero,
            bad_obs=zero,
            gait=gait_reset(xp, dof_vel),
            dof_vel=dof_vel,
            actions=dof_vel * 0.0,
            spawn=zero if spawn is None else spawn,
        )

    def full_state(self, state: dict, ep: EpisodeState) -> dict:
        """The engine's ``state`` plus the gait fields of ``ep``: every :data:`rewardspec.state.FIELDS` entry."""
        return {**state, **gait_fields(ep.gait, ep.episode_length, self.dt)}

    def command_dict(self, commands) -> dict:
        """``{name: (N,)}`` view of the command matrix, as the compiled reward takes it."""
        return {name: commands[:, i] for i, name in enumerate(self.command_names)}

    def observe(self, xp, state: dict, commands, u):
        """The spec's observation (N, D) with uniform noise in +-``obs_noise`` from ``u`` (N, num_uniforms)."""
        obs = self.compiled.observe(state, self.command_dict(commands))
        if any(self.obs_noise):
            amp = const(xp, obs, self.obs_noise)
            obs = obs + (2.0 * self.draws(u, "noise") - 1.0) * amp
        return obs

    def pushes(self, xp, ep: EpisodeState, u):
        """legged_gym's random pushes: ``(due, vel_xy)``, due (N,) bool on every ``push_interval_s`` of an episode
        (not at its start), and the trunk's new world xy velocity (N, 2), uniform in ``+-push_vel``."""
        steps = ep.episode_length  # policy steps since the reset, before this one
        due = (steps > 0.0) & (xp.remainder(steps, self.push_steps) == 0.0)
        return due, (2.0 * self.draws(u, "push") - 1.0) * self.push_vel

    def next_spawn(self, xp, ep: EpisodeState, ended, terminated, u):
        """legged_gym's terrain curriculum: the spawn rings (N,) after the episodes where ``ended`` end."""
        spawn = ep.spawn
        climbed = xp.floor(ep.episode_max_level + 0.5) - spawn  # levels gained above the spawn ring
        up = climbed >= self.promote_levels
        down = terminated & (climbed < 1)  # fell without climbing a level
        new = spawn + xp.where(up, 1.0, 0.0) - xp.where(down, 1.0, 0.0)
        top = float(max(self.num_levels - self.promote_levels, 0))  # highest spawn that can still promote
        rand = xp.floor(self.draws(u, "ring")[:, 0] * (top + 1.0))  # solved the top: a random ring (legged_gym)
        new = xp.where(new > top, rand, xp.where(new < 0.0, 0.0, new))
        return xp.where(ended, new, spawn)

    # ------------------------------------------------------------------ one step
    def evaluate(self, xp, ep: EpisodeState, state: dict, exploded):
        """Reward, terminations, time-outs and validity of the state after physics; updates the sums.

        ``exploded`` (N,) bool is the engine's verdict on its state: those samples are invalid and their
        episodes end (neither a fall nor a time-out); their terms are not blamed as non-finite.
        Returns ``(ep, parts)`` where ``parts`` is a dict of the :class:`StepOut` entries known before
        the reset (everything but ``obs``, ``factors`` and ``bad_obs_columns``).
        """
        commands = self.command_dict(ep.commands)
        length = ep.episode_length + 1.0
        gait = advance_gait(xp, ep.gait, state["foot_contact"], ep.dof_vel, ep.actions, self.dt)
        state = {**state, **gait_fields(gait, length, self.dt)}
        _, terms = self.compiled.reward(state, commands)
        if self.term_names:
            stacked = xp.stack([terms[n] for n in self.term_names], axis=-1)  # (N, T) scaled terms
            finite = xp.isfinite(stacked)
            bad_terms = xp.sum(xp.where(finite | exploded[:, None], 0.0, 1.0), 0)  # (T,)
            invalid = ~xp.all(finite, -1)
            stacked = xp.where(finite, stacked, 0.0)
            reward = self._clip_total(xp, xp.sum(stacked, -1)) * self.dt
        else:
            like = state["base_height"]
            stacked = like[:, None][:, :0]  # (N, 0)
            bad_terms = like[:0]  # (0,)
            invalid = ~xp.isfinite(like)
            reward = self._clip_total(xp, like * 0.0) * self.dt
        invalid = invalid | exploded | (ep.bad_obs > 0.5)  # last step's observation was non-finite: restart now
        terminated, why = self.compiled.terminations(state, commands)
        terminated = terminated & ~invalid
        fall_cause = self.fall_cause(xp, state["projected_gravity"], why, terminated)
        time_out = (length >= ep.time_limit) & ~terminated & ~invalid
        done = terminated | time_out | invalid
        reward = xp.where(invalid, 0.0, reward)
        ep_reward = ep.episode_reward + reward
        ep_terms = ep.episode_terms + stacked * self.dt
        metrics = self.compiled.metrics(state, commands)

        def sane(x):  # an exploded state's metrics are not the robot's: 0
            return xp.where(exploded, 0.0, x)

        level, speed = sane(state["terrain_level"]), sane(metrics["forward_speed"])
        track = sane(xp.abs(speed - metrics["tracking"])) if self.tracks else speed * 0.0
        d = xp.where(done, 1.0, 0.0)
        parts = dict(terms=stacked, reward=reward, done=done, time_out=time_out, terminated=terminated, invalid=invalid,
                     exploded=exploded, ep_reward=ep_reward * d, ep_length=length * d, ep_terms=ep_terms * d[:, None],
                     speed=speed, track_error=track, level=level, height_interval=sane(state["height_interval"]),
                     bad_terms=bad_terms, fall_cause=fall_cause)
        ep = ep._replace(episode_length=length, episode_reward=ep_reward, episode_terms=ep_terms,
                         episode_max_level=xp.maximum(ep.episode_max_level, level), gait=gait)
        return ep, parts

    def fall_cause(self, xp, gravity, why: dict, terminated):
        """(N, 4 + K) floats, zero where not ``terminated``: the tip axis one-hot (:data:`FALL_AXES`), then the
        terminations that fired.  The tip axis is the largest component of upright x gravity (body frame)."""
        g0x, g0y, g0z = self.gravity_upright
        gx, gy, gz = gravity[:, 0], gravity[:, 1], gravity[:, 2]
        ax = abs(g0y * gz - g0z * gy)  # |rotation axis| components: sin(tilt) spread over body x, y, z
        ay = abs(g0z * gx - g0x * gz)
        az = abs(g0x * gy - g0y * gx)
        untilted = g0x * gx + g0y * gy + g0z * gz > math.cos(math.radians(UNTILTED_DEG))
        about_x = ~untilted & (ax >= ay) & (ax >= az)
        about_y = ~untilted & ~about_x & (ay >= az)
        about_z = ~untilted & ~about_x & ~about_y
        fired = [about_x, about_y, about_z, untilted] + [why[n] for n in self.termination_names]
        return xp.stack([xp.where(f & terminated, 1.0, 0.0) for f in fired], axis=-1)

    def _clip_total(self, xp, total):
        clip = self.spec.reward_clip_min
        return total if clip is None else xp.where(total < float(clip), float(clip), total)

    def restart(self, xp, ep: EpisodeState, reset, u):
        """Zero the episode sums and gait where ``reset`` (bool (N,)), draw those commands, resample due ones."""
        keep = xp.where(reset, 0.0, 1.0)
        ep = ep._replace(episode_length=ep.episode_length * keep,
                         time_limit=xp.where(reset, self.max_episode_length, ep.time_limit),  # later: full episodes
                         episode_reward=ep.episode_reward * keep,
                         episode_terms=ep.episode_terms * keep[:, None], episode_max_level=ep.episode_max_level * keep,
                         gait=restart_gait(xp, ep.gait, reset))
        if not self.command_names:
            return ep
        commands = xp.where(reset[:, None], self.draw_commands(xp, self.draws(u, "reset")), ep.commands)
        every = const(xp, commands, self.resample_steps)
        steps = ep.episode_length[:, None]
        due = (xp.remainder(steps, every) == 0.0) & (steps > 0.0)  # resample_s divides the episode length
        commands = xp.where(due, self.draw_commands(xp, self.draws(u, "resample")), commands)
        return ep._replace(commands=commands)


def episode_step(task: Task, xp, engine: Engine, ep: EpisodeState, actions, u):
    """One policy step of every env: physics, reward, terminations, curriculum, auto-reset, observation.

    ``u`` are the step's uniform draws (N, ``task.num_uniforms``).  Returns ``(EpisodeState, StepOut)``.
    """
    es = ep.engine
    if task.push_steps:
        due, vel_xy = task.pushes(xp, ep, u)
        es = engine.push(es, due, vel_xy)
    es, exploded = engine.step(es, actions)
    ep, parts = task.evaluate(xp, ep, engine.state(es), exploded)
    reset = parts["done"]
    if task.curriculum:
        ep = ep._replace(spawn=task.next_spawn(xp, ep, reset, parts["terminated"], u))
    es = engine.reset(es, reset, ep.spawn)
    ep = task.restart(xp, ep, reset, u)
    state = engine.state(es)
    obs = task.observe(xp, task.full_state(state, ep), ep.commands, u)
    finite = xp.isfinite(obs)
    bad_obs = ~xp.all(finite, -1)
    ep = ep._replace(engine=es, bad_obs=xp.where(bad_obs, ep.bad_obs * 0.0 + 1.0, ep.bad_obs * 0.0),  # same dtype
                     dof_vel=state["dof_vel"], actions=state["actions"])
    parts["invalid"] = parts["invalid"] | bad_obs  # this sample is masked; the env restarts at the next step
    out = StepOut(obs=xp.where(finite, obs, 0.0), factors=engine.env_factors(es),
                  bad_obs_columns=xp.sum(xp.where(finite, 0.0, 1.0), 0), **parts)
    return ep, out


def episode_reset(task: Task, xp, engine: Engine, es, u, spawn):
    """Every env fresh on rings ``spawn`` (N,) float32: ``(EpisodeState, obs, factors)`` at the start of training
    or evaluation (``es`` the engine state to start from; None for a stateful backend)."""
    like = engine.state(es)["base_height"]
    es = engine.reset(es, xp.isfinite(like) | ~xp.isfinite(like), spawn)  # every env
    state = engine.state(es)
    ep = task.initial(xp, u, state["base_height"], state["dof_vel"], engine=es, spawn=spawn)
    obs = task.observe(xp, task.full_state(state, ep), ep.commands, u)
    return ep, obs, engine.env_factors(es)

