"""``rma play``: roll a checkpoint out on any backend, render env 0 with MuJoCo, plot its reward terms.

The backend's trajectory (``backend.qpos()``: MuJoCo-ordered ``qpos`` of every
env) is replayed into the shared A1 model of :mod:`rewardspec.robot` (built
with the spec's terrain and visual meshes) and drawn by ``mujoco.Renderer``
with a camera that follows the trunk.  Headless rendering needs an offscreen
GL: ``MUJOCO_GL=egl`` (the default this command sets when unset) or
``osmesa``.  GIFs are written with Pillow; ``.mp4`` needs ``imageio`` with
ffmpeg, otherwise the command says so.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from rma.errors import RMAError
from rma.evaluate import prepare

_FPS_MAX = 50  # GIF frame delays are multiples of 10 ms: 50 fps at most


def rollout(env, policy, steps: int):
    """Run ``steps`` policy steps; returns env 0's qpos (T+1, nq), per-term rewards (T, terms) and dones (T,)."""
    qpos, terms, dones = [_qpos(env)[0]], [], []
    for _ in range(steps):
        step = env.step(policy(env))
        qpos.append(_qpos(env)[0])
        terms.append(torch.stack([env.last_terms[n][0] for n in env.term_names]).cpu().numpy())
        dones.append(bool(step.dones[0]))
    return np.stack(qpos), np.stack(terms) if terms else np.zeros((0, len(env.term_names))), np.array(dones)


def _qpos(env) -> np.ndarray:
    backend = env.backend
    if not hasattr(backend, "qpos"):
        raise RMAError(f"backend {backend.name}: has no qpos() to render from")
    q = backend.qpos()
    return q.detach().cpu().numpy() if isinstance(q, torch.Tensor) else np.asarray(q)


def render(spec, qpos: np.ndarray, width: int, height: int, every: int = 1) -> list[np.ndarray]:
    """RGB frames (H, W, 3) of the A1 at each ``every``-th row of ``qpos``, camera tracking the trunk."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from rewardspec.robot import build_model

    model = build_model(spec.control, spec.terrain, visual=True)
    if qpos.shape[1] != model.nq:
        raise RMAError(f"backend qpos has {qpos.shape[1]} values, the render model expects {model.nq}")
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # noqa: BLE001 - any GL failure becomes one line
        gl = os.environ.get("MUJOCO_GL", "")
        raise RMAError(f"cannot open an offscreen OpenGL context (MUJOCO_GL={gl}): "
                       f"{str(exc).splitlines()[0][:120]}; try MUJOCO_GL=egl or osmesa") from None
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = 2.2, 120.0, -20.0
    frames = []
    try:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            camera.lookat[:] = data.qpos[:3]
            renderer.update_scene(data, camera)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return frames


def write_video(path: str, frames: list[np.ndarray], fps: float) -> None:
    """``.gif`` with Pillow, ``.mp4`` with imageio+ffmpeg when available."""
    ext = os.path.splitext(path)[1].lower()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if ext == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
        return
    try:
        import imageio.v2 as imageio

        imageio.mimwrite(path, frames, fps=fps)
    except Exception as exc:  # noqa: BLE001 - missing package or encoder
        raise RMAError(f"--out {path}: cannot write mp4 here ({type(exc).__name__}: no imageio/ffmpeg "
                       "encoder); use a .gif") from None


def plot_terms(path: str, terms: np.ndarray, names: list[str], dt: float, dones: np.ndarray) -> None:
    """PNG of each reward term (scaled, per second) of env 0 over the rollout; episode ends dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(terms.shape[0]) * dt
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, name in enumerate(names):
        ax.plot(t, terms[:, i], label=name, lw=1.2)
    for end in t[dones]:
        ax.axvline(end, color="k", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("scaled reward term (per s)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def play(ckpt_path: str, backend: str, spec_path: str, out: str, plot: str | None = None, seconds: float = 5.0,
         num_envs: int = 1, device: str = "cpu", seed: int = 0, commands: dict | None = None,
         spawn_level: int = 0, width: int = 480, height: int = 360) -> dict:
    """Render ``seconds`` of the policy to ``out`` (.gif/.mp4) and optionally plot the reward terms."""
    if os.path.splitext(out)[1].lower() not in (".gif", ".mp4"):
        raise RMAError(f"--out {out}: must end in .gif or .mp4")
    if seconds <= 0:
        raise RMAError(f"--seconds {seconds}: must be > 0")
    os.environ.setdefault("MUJOCO_GL", "egl")  # before any mujoco import by the backend
    env, policy, _ = prepare(ckpt_path, backend, spec_path, num_envs, device, seed, commands, spawn_level)
    env.reset()
    steps = max(1, int(round(seconds / env.dt)))
    qpos, terms, dones = rollout(env, policy, steps)
    every = max(1, int(round(1.0 / (env.dt * _FPS_MAX))))
    frames = render(env.spec, qpos, width, height, every)
    write_video(out, frames, fps=1.0 / (env.dt * every))
    if plot:
        plot_terms(plot, terms, env.term_names, env.dt, dones)
    print(f"rma: wrote {out} ({len(frames)} frames, {steps * env.dt:.1f} s)" + (f" and {plot}" if plot else ""))
    return {"frames": len(frames), "steps": steps, "falls": int(dones.sum())}
