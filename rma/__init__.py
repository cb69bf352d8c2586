"""rma: the Rapid Motor Adaptation trainer of rewardspec (Kumar et al., 2021).

Phase 1 (teacher): PPO trains ``pi(x_t, a_{t-1}, z_t)`` with ``z_t = mu(e_t)``, an
encoder of the privileged environment factors.  Phase 2 (student): the
adaptation module ``phi`` learns ``z_hat`` from the last 50 observations and
replaces ``mu``, so the student needs no privileged information.

Pieces: :mod:`rma.env` (backend + compiled spec -> observations, rewards,
terminations, curriculum), :mod:`rma.collect` (PPO rollouts over either driver), :mod:`rma.ppo`,
:mod:`rma.models`, :mod:`rma.runner` (teacher loop), :mod:`rma.student`, :mod:`rma.evaluate`,
:mod:`rma.play`, :mod:`rma.cli` (``rma train | eval | play``).
"""

from rma.errors import RMAError

__all__ = ["RMAError"]
