"""The task layer: what an episode means (observation, commands, reward x dt, terminations vs time-outs,
exploded envs, random pushes, auto-reset, curriculum, env factors, the gait memory), written once over an
array namespace for every backend; a backend is only a physics engine.

See :mod:`rewardspec.task.episode` for the step, :mod:`rewardspec.task.gait` for the carried gait fields and
:mod:`rewardspec.task.engines` for the engines.
"""

from rewardspec.task.episode import Engine, EpisodeState, StepOut, Task, episode_reset, episode_step

__all__ = ["Engine", "EpisodeState", "StepOut", "Task", "episode_reset", "episode_step"]
