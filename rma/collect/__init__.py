"""Collecting: a spec and a backend become a vectorised env, and the env's steps become PPO rollouts.

:mod:`~rma.collect.build` loads the spec and builds the backend and the env with one-line errors;
:mod:`~rma.collect.env` (:class:`RMAEnv`) drives the task layer step by step over torch, or through
:mod:`~rma.collect.fused` (MJX on an accelerator, one jitted JAX program per step or rollout);
:mod:`~rma.collect.columns` is the packed row layout both paths write; :mod:`~rma.collect.collector`
gathers a :class:`Rollout` over either driver; :mod:`~rma.collect.metrics` accumulates the episode
and locomotion metrics on the device.  Nothing here knows about networks' training, only the
teacher's forward pass that the fused rollout runs inside JAX.
"""
