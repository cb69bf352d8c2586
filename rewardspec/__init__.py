"""rewardspec: declare locomotion rewards once, compile to JAX or torch, run on any backend.

>>> import rewardspec
>>> spec = rewardspec.load("specs/plain.yaml")
>>> fns = rewardspec.compile(spec, target="torch")
>>> total, terms = fns.reward(state, commands)

Frameworks (jax, torch, mujoco, pybullet) are imported lazily, only by the
compile target or backend that needs them.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["load", "compile", "SpecError", "__version__"]


def load(path):
    """Load, resolve ``extends`` and check a YAML spec; returns a :class:`rewardspec.spec.Spec`."""
    from rewardspec.dsl import load as _load

    return _load(path)


def compile(spec, target="jax"):  # noqa: A001 - the public name is the product's verb
    """Compile a checked spec into pure reward/termination functions for ``target`` ("jax" | "torch")."""
    from rewardspec.dsl import compile as _compile

    return _compile(spec, target=target)


def __getattr__(name):
    if name == "SpecError":
        from rewardspec.dsl.errors import SpecError

        return SpecError
    raise AttributeError(name)
