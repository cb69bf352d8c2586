"""Learning: the RMA networks, the two training phases, the loop that runs them and what it writes.

:mod:`~rma.learn.models` (encoder mu, policy pi, critic, adaptation module phi, deployable student),
:mod:`~rma.learn.normalizer`, :mod:`~rma.learn.ppo` (phase 1's update), :mod:`~rma.learn.runner`
(the shared loop and the teacher runner), :mod:`~rma.learn.student` (phase 2),
:mod:`~rma.learn.train` (``rma train``: config resolution, building, running),
:mod:`~rma.learn.checkpoint` (save, validated load, rebuilding the networks),
:mod:`~rma.learn.logger` (metrics CSV, TensorBoard, progress line) and
:mod:`~rma.learn.distributed` (torchrun / DDP).  It collects through :mod:`rma.collect`.
"""
