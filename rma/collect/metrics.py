"""Episode and locomotion metrics, accumulated on the device and read once per iteration / eval.

Definitions (the same in training logs and ``rma eval``):

* ``episodes`` = ``falls`` + ``time_outs`` + ``nonfinite_ends``: episodes that
  ended in the window, by a spec termination (a fall), by reaching
  ``episode_s`` (a time-out), or restarted because the state or reward went
  non-finite (neither a fall nor a survival).
* ``fall_rate``: ``falls / (falls + time_outs + running)``, ``running`` the
  episodes still going when the window closes (they did not fall in it): one
  iteration's rollout in training, the whole rollout in ``rma eval``.  So an
  early iteration in which a few envs fell and the rest are still standing is
  not 100 %; ``None`` only when nothing was counted.
* ``survival``: fraction of envs with no fall in the window.
* ``episode_length_frac``: mean length of the episodes that ended, as a
  fraction of ``episode_s`` (1.0: every one timed out); needs
  ``episode_steps`` (``None`` without it or when none ended).
* ``forward_speed``: mean body-frame velocity along ``env.forward_axis`` (body
  z in the bipedal stance) over every env step.
* ``tracking_error``: mean ``|forward speed - speed command|`` over every env
  step (``None`` when the spec has no command to track).
* ``max_terrain_level`` / ``mean_terrain_level``: per env, the highest
  ``terrain_level`` it reached during the window; max and mean over envs.
* ``total_climb_height``: mean over envs of that highest level times
  ``height_interval`` (m climbed above the pit floor, stair heights only).
* ``reward_terms``: mean episode sum of each reward term (already ``* dt``)
  over the episodes that ended; ``episode_reward`` the mean of their totals.
  When none ended and the caller passes the running episodes' sums (``rma
  eval`` does), their means so far instead (the result's ``reward_terms_over``
  is then ``running``, else ``ended``).
"""

from __future__ import annotations

import torch

from rewardspec.task.episode import FALL_AXES

# The scalar metrics :meth:`EpisodeStats.read` returns (besides its per-term ``reward_terms`` dict).
WINDOW_METRICS = ("episodes", "falls", "time_outs", "nonfinite_ends", "running", "fall_rate", "survival",
                  "episode_reward", "episode_length_s", "episode_length_frac", "forward_speed", "tracking_error",
                  "max_terrain_level", "mean_terrain_level", "total_climb_height")


class EpisodeStats:
    """Masked sums on the device; :meth:`read` does the only host transfer."""

    def __init__(self, num_envs: int, term_names: list[str], device, episode_steps: int = 0,
                 termination_names: tuple[str, ...] | list[str] = ()):
        self.term_names = list(term_names)
        self.termination_names = list(termination_names)
        self.num_envs, self.device = num_envs, device
        self.episode_steps = int(episode_steps)  # policy steps of a full episode (episode_s / dt); 0: unknown
        self.reset()

    def reset(self) -> None:
        """Zero every accumulator (start of a logging window)."""
        z = torch.zeros((), device=self.device)
        self.ended, self.falls, self.time_outs = z.clone(), z.clone(), z.clone()
        self.ep_reward, self.ep_length = z.clone(), z.clone()
        self.ep_terms = torch.zeros(len(self.term_names), device=self.device)
        self.steps, self.speed, self.track = z.clone(), z.clone(), z.clone()
        self.window_level = torch.zeros(self.num_envs, device=self.device)
        self.window_climb = torch.zeros(self.num_envs, device=self.device)
        self.env_fell = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        self.fall_causes = torch.zeros(len(FALL_AXES) + len(self.termination_names), device=self.device)

    def record_step(self, speed, track_err, level, height_interval) -> None:
        """Per-step quantities of every env (speed, |speed - command|, terrain level)."""
        self.steps += speed.shape[0]
        self.speed += speed.sum()
        if track_err is not None:
            self.track += track_err.sum()
        self.window_level = torch.maximum(self.window_level, level)
        self.window_climb = torch.maximum(self.window_climb, level * height_interval)

    def record_episodes(self, done, fell, timed_out, ep_reward, ep_length, ep_terms) -> None:
        """Episodes ending this step (or rollout): ``done``/``fell``/``timed_out`` are ``(N,)`` bools, or a
        rollout's ``(T, N)`` flattened step-major to ``(T*N,)``; the sums are per env and step alike."""
        d = done.float()
        self.ended += d.sum()
        self.falls += fell.float().sum()
        self.env_fell |= fell.bool().reshape(-1, self.num_envs).any(0)  # did env n fall at any of the T steps
        self.time_outs += timed_out.float().sum()
        self.ep_reward += (ep_reward * d).sum()
        self.ep_length += (ep_length * d).sum()
        self.ep_terms += (ep_terms * d[:, None]).sum(0)

    def record_falls(self, fall_cause) -> None:
        """Count a step's (or rollout's) falls by tip axis and by termination (``StepOut.fall_cause``, (M, 4 + K))."""
        self.fall_causes += fall_cause.sum(0)

    def fall_causes_read(self) -> dict:
        """``falls_by_axis`` and ``falls_by_termination`` counts (a host read)."""
        counts = [int(v) for v in self.fall_causes.tolist()]
        k = len(FALL_AXES)
        return {"falls_by_axis": dict(zip(FALL_AXES, counts[:k], strict=True)),
                "falls_by_termination": dict(zip(self.termination_names, counts[k:], strict=True))}

    def read(self, dt: float, has_command: bool, running=0, running_sums=None) -> dict:
        """All metrics as Python numbers (one device-to-host transfer).

        ``running``: episodes still going when the window closes (an int or a device scalar, e.g.
        :meth:`rma.collect.env.RMAEnv.running_episodes`).  ``running_sums``: optional ``(reward, terms)`` device sums
        (a scalar and ``(T,)``) of those episodes so far; when no episode ended, ``reward_terms`` and
        ``episode_reward`` are their means over the running episodes (``reward_terms_over`` says which).
        """
        t = len(self.term_names)
        sums = running_sums or (torch.zeros((), device=self.device), torch.zeros(t, device=self.device))
        live = torch.as_tensor(running, dtype=torch.float32, device=self.device)
        packed = torch.cat([torch.stack([self.ended, self.falls, self.time_outs, self.ep_reward, self.ep_length,
                                         self.steps, self.speed, self.track,
                                         self.window_level.max(), self.window_level.mean(),
                                         self.window_climb.mean(), self.env_fell.float().mean(), live,
                                         sums[0].float()]),
                            self.ep_terms, sums[1].float()]).tolist()
        (ended, falls, time_outs, ep_reward, ep_length, steps, speed, track, lmax, lmean, climb, fell, running,
         live_reward) = packed[:14]
        ep_terms, live_terms = packed[14:14 + t], packed[14 + t:]
        counted = falls + time_outs + running
        per_ep = max(ended, 1.0)
        over = "ended" if ended or not (running_sums and running) else "running"
        if over == "running":  # no episode ended: the running episodes' sums so far
            ep_reward, ep_terms, per_ep = live_reward, live_terms, running
        out = {
            "episodes": int(ended),
            "falls": int(falls),
            "time_outs": int(time_outs),
            "nonfinite_ends": int(ended - falls - time_outs),
            "running": int(running),
            "fall_rate": falls / counted if counted else None,
            "survival": 1.0 - fell,
            "episode_reward": ep_reward / per_ep if ended or over == "running" else None,
            "episode_length_s": ep_length * dt / per_ep if ended else None,
            "episode_length_frac": ep_length / per_ep / self.episode_steps if ended and self.episode_steps else None,
            "forward_speed": speed / max(steps, 1.0),
            "tracking_error": track / max(steps, 1.0) if has_command else None,
            "max_terrain_level": lmax,
            "mean_terrain_level": lmean,
            "total_climb_height": climb,
            "reward_terms": {n: v / per_ep for n, v in zip(self.term_names, ep_terms, strict=True)}
            if ended or over == "running" else {n: None for n in self.term_names},
        }
        if running_sums is not None:
            out["reward_terms_over"] = over
        return out
