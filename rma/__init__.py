"""rma: the Rapid Motor Adaptation trainer of rewardspec (Kumar et al., 2021).

Phase 1 (teacher): PPO trains ``pi(x_t, a_{t-1}, z_t)`` with ``z_t = mu(e_t)``, an
encoder of the privileged environment factors.  Phase 2 (student): the
adaptation module ``phi`` learns ``z_hat`` from the last 50 observations and
replaces ``mu``, so the student needs no privileged information.

Layout, by role: :mod:`rma.collect` (spec + backend -> env -> rollouts), :mod:`rma.learn`
(networks, PPO teacher, student, the training loop, checkpoints), :mod:`rma.inspect` (eval, play,
curve, report, bench) and :mod:`rma.export` (deployable policy files); at the top
:mod:`rma.cli` (``rma train | eval | play | curve | report | export``), :mod:`rma.config`,
:mod:`rma.errors` and :mod:`rma.rundir` (run-directory safety), which every role shares.
"""

from rma.errors import RMAError

__all__ = ["RMAError"]
