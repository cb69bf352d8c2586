"""The task layer: what an episode means (observation, commands, reward x dt, terminations vs time-outs,
auto-reset, curriculum, env factors), written once over an array namespace for every backend.

See :mod:`rewardspec.task.episode` for the step and :mod:`rewardspec.task.engines` for the engines.
"""

from rewardspec.task.episode import Engine, StepOut, Task, TaskState, episode_reset, episode_step

__all__ = ["Engine", "StepOut", "Task", "TaskState", "episode_reset", "episode_step"]
