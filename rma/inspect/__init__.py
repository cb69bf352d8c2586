"""Inspecting: how a trained policy behaves, how a run went, and how fast the trainer goes.

:mod:`~rma.inspect.evaluate` (``rma eval``: metrics of a checkpoint on any backend),
:mod:`~rma.inspect.play` (``rma play``: rendered rollout and reward-term plot),
:mod:`~rma.inspect.curve` (``rma curve``: learning curves from ``metrics.csv``),
:mod:`~rma.inspect.report` (``rma report``: one HTML page of a run),
:mod:`~rma.inspect.gl` (the offscreen OpenGL backend the renderers share) and
:mod:`~rma.inspect.bench` (``python -m rma.inspect.bench``: backend, env, collection and iteration
steps/s side by side).  It reads what :mod:`rma.learn` wrote and runs envs from :mod:`rma.collect`.
"""
