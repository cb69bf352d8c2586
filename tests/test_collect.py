"""One packed layout for both collection paths (rma.collect.columns), and play's per-term rewards on fused MJX."""

import os
from types import SimpleNamespace

import numpy as np
import torch

from rewardspec.task import StepOut
from rma.collect.columns import Columns, TaskView

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N = 3
TASK = SimpleNamespace(obs_dim=5, term_names=["alive", "cost"], command_names=["vel_x"], termination_names=["down"])


def _step(g: torch.Generator):
    """A StepOut (N envs) of distinct random values, flags as bools, with its task view and policy blocks."""
    t, d = len(TASK.term_names), TASK.obs_dim
    widths = {"obs": d, "factors": 19, "ep_terms": t, "terms": t, "fall_cause": 5}
    flags = ("done", "time_out", "terminated", "invalid", "exploded")
    fields = {}
    for name in StepOut._fields:
        if name in flags:
            fields[name] = torch.rand(N, generator=g) > 0.5
        elif name in ("bad_terms", "bad_obs_columns"):
            fields[name] = torch.randint(0, N + 1, (t if name == "bad_terms" else d,), generator=g).float()
        else:
            fields[name] = torch.randn((N, widths[name]) if name in widths else (N,), generator=g)
    view = TaskView(torch.randint(0, 100, (N,), generator=g).float(), torch.randn(N, 1, generator=g))
    acted = {"actions": torch.randn(N, 12, generator=g), "log_prob": torch.randn(N, generator=g),
             "value": torch.randn(N, generator=g), "mu": torch.randn(N, 12, generator=g)}
    return StepOut(**fields), view, acted


def test_columns_pack_alike_in_jnp_and_torch_and_unpack_to_the_same_step():
    import jax.numpy as jnp

    out, view, acted = _step(torch.Generator().manual_seed(0))
    columns = Columns(TASK, 19, acting=True)
    rows, counts = columns.pack(torch, out, view, acted), columns.pack_counts(torch, out)
    assert rows.shape == (N, columns.width) and counts.shape == (2 + 5,)
    as_jnp = (lambda x: jnp.asarray(x.numpy()))  # noqa: E731
    j_out = StepOut(*(as_jnp(v) for v in out))
    j_view = TaskView(*(as_jnp(v) for v in view))
    j_rows = columns.pack(jnp, j_out, j_view, {k: as_jnp(v) for k, v in acted.items()})
    np.testing.assert_array_equal(np.asarray(j_rows), rows.numpy())  # the same bytes on both sides
    back, back_view, back_acted = columns.unpack(rows[None], counts[None])  # a (T=1, N, K) buffer
    for name, value in out._asdict().items():
        got = getattr(back, name)[0]
        assert got.dtype == value.dtype and torch.equal(got, value), name  # flags come back as bools
    assert torch.equal(back_view.episode_length[0], view.episode_length)
    assert torch.equal(back_view.commands[0], view.commands)
    assert all(torch.equal(back_acted[k][0], v) for k, v in acted.items())
    stepping = Columns(TASK, 19)  # a step's rows: no policy blocks
    assert stepping.width == columns.width - 2 * 12 - 2 and stepping.unpack(rows[:, :stepping.width], counts)[2] == {}


def test_play_on_mjx_with_the_fused_driver_writes_a_gif_and_a_terms_plot(tmp_path, monkeypatch):
    """``rma play`` over MJX with the fused driver (forced on the CPU): env 0's per-term rewards are recorded."""
    from PIL import Image

    from rewardspec.backends import is_functional
    from rma.collect.fused import FusedDriver
    from rma.inspect import play as play_mod

    monkeypatch.setattr(FusedDriver, "supported", staticmethod(lambda backend, device: is_functional(backend)))
    runs = []

    def spy(env, *args, **kwargs):
        assert env.fused
        runs.append(record(env, *args, **kwargs))
        return runs[-1]

    record = play_mod.rollout
    monkeypatch.setattr(play_mod, "rollout", spy)
    gif, png = tmp_path / "fused.gif", tmp_path / "terms.png"
    result = play_mod.play(os.path.join(ROOT, "policies", "plain_teacher_gpu5min.pt"), "mjx",
                           os.path.join(ROOT, "specs", "plain.yaml"), str(gif), plot=str(png), seconds=0.06,
                           width=64, height=48)
    (run,) = runs
    assert result["steps"] == 3 and run.terms.shape == (3, len(run.term_names)) and run.term_names
    assert np.isfinite(run.terms).all() and np.abs(run.terms).sum(-1).min() > 0  # every step has terms
    with Image.open(gif) as im:
        assert im.size == (64, 48) and im.n_frames == 4  # 3 steps + the initial pose
    assert png.stat().st_size > 5000
