"""``rma play``: roll a checkpoint out on any backend, render it with MuJoCo, plot env 0's reward terms.

The backend's trajectory (``backend.qpos()``: MuJoCo-ordered ``qpos`` of every
env) is replayed into the shared A1 model of :mod:`rewardspec.robot` (built
with the spec's terrain and visual meshes, plus a checker floor and a light
sky for depth) and drawn by ``mujoco.Renderer`` with a tracking camera on the
trunk: one model, one ``MjData`` and one renderer for every frame, a
kinematics pass per pose and a draw whose GL work :class:`Look` sets (by
default no multisampling and no shadow pass, which this scene does not show;
``bench/play_speed.py`` times it against the old way).  Every frame carries
an overlay: time, forward speed, the speed command and the step's reward.
With ``--num-envs N`` the first ``min(N, 4)`` envs are shown side by side.
Rendering is offscreen: ``MUJOCO_GL`` when set, else the first of EGL and
OSMesa that works here (:mod:`rma.inspect.gl`).  GIFs are written with Pillow (each
frame's palette by the fast octree); ``.mp4`` needs ``imageio`` with ffmpeg,
otherwise the command says so.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass

import numpy as np
import torch

from rewardspec.progress import Bar
from rma.errors import RMAError
from rma.inspect import gl
from rma.inspect.curve import check_image_out
from rma.inspect.evaluate import prepare

_FPS_MAX = 50  # GIF frame delays are multiples of 10 ms: 50 fps at most
_MAX_PIXELS = 4096  # --width/--height: the offscreen buffer is sized to fit (rma.inspect.gl.open_renderer), up to this
MAX_TILES = 4  # envs shown side by side at most
_CAMERA = {"distance": 1.6, "azimuth": 135.0, "elevation": -12.0}  # close enough that the A1 fills the frame


@dataclass
class Recording:
    """What :func:`rollout` records: ``k`` shown envs, ``T`` policy steps (rows ``0..T`` are poses)."""

    qpos: np.ndarray  # (T+1, k, nq) MuJoCo qpos of the shown envs, initial pose first
    speed: np.ndarray  # (T+1, k) forward speed (m/s, the spec's metrics.forward_speed)
    command: np.ndarray | None  # (T+1, k) the speed command, None when the spec has none
    reward: np.ndarray  # (T+1, k) total reward rate of the step that led to the pose (per s; row 0 NaN)
    terms: np.ndarray  # (T, terms) env 0's scaled reward terms (per s)
    dones: np.ndarray  # (T,) bool: env 0's episode ended at this step
    term_names: list[str]
    command_name: str
    dt: float


def rollout(env, policy, steps: int, shown: int = 1) -> Recording:
    """Run ``steps`` policy steps, recording the first ``shown`` envs (poses, speed, command, reward)."""
    k = max(1, min(shown, env.num_envs))

    def snapshot():
        speed, tracked = env.metrics_now()
        command = tracked[:k].cpu().numpy() if tracked is not None else None
        return _qpos(env)[:k], speed[:k].cpu().numpy(), command

    q0, s0, c0 = snapshot()
    qpos, speed, command, reward = [q0], [s0], [c0], [np.full(k, np.nan)]
    terms, dones = [], []
    with Bar(steps, "play: simulate", unit="step") as bar:
        for _ in range(steps):
            step = env.step(policy(env))
            q, s, c = snapshot()
            qpos.append(q)
            speed.append(s)
            command.append(c)
            reward.append((step.rewards[:k] / env.dt).cpu().numpy())
            terms.append(torch.stack([env.last_terms[n][0] for n in env.term_names]).cpu().numpy())
            dones.append(bool(step.dones[0]))
            bar.update()
    return Recording(
        qpos=np.stack(qpos), speed=np.stack(speed), command=np.stack(command) if env.tracks else None,
        reward=np.stack(reward), terms=np.stack(terms) if terms else np.zeros((0, len(env.term_names))),
        dones=np.array(dones, dtype=bool), term_names=list(env.term_names), command_name=env.tracking_name,
        dt=env.dt)


def _qpos(env) -> np.ndarray:
    backend = env.backend
    if not hasattr(backend, "qpos"):
        raise RMAError(f"backend {backend.name}: has no qpos() to render from")
    q = backend.qpos()
    return q.detach().cpu().numpy() if isinstance(q, torch.Tensor) else np.asarray(q)


def scene_model(spec):
    """The A1 render model: the spec's terrain and meshes, a checker floor with grid lines, a light sky."""
    import mujoco

    from rewardspec.robot.a1 import FLOOR_GEOM, build_spec

    ms = build_spec(spec.terrain, control=spec.control, visual=True)
    ms.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                   rgb1=[0.62, 0.76, 0.92], rgb2=[0.97, 0.98, 1.0], width=256, height=1536)
    ms.add_texture(name="checker", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                   rgb1=[0.78, 0.80, 0.83], rgb2=[0.62, 0.65, 0.69], mark=mujoco.mjtMark.mjMARK_EDGE,
                   markrgb=[0.85, 0.87, 0.9], width=256, height=256)
    floor_material = ms.add_material(name="checker", texrepeat=[2.0, 2.0], texuniform=True, reflectance=0.05)
    floor_material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"  # 0.5 m squares (a 1 m period)
    floor = ms.geom(FLOOR_GEOM)
    floor.material, floor.rgba = "checker", [1.0, 1.0, 1.0, 1.0]
    floor.size = [20.0, 20.0, 0.05]  # a finite plane so the checker is drawn out to the horizon
    ms.visual.headlight.ambient = [0.45, 0.45, 0.45]
    return ms.compile()


@functools.lru_cache(maxsize=8)
def _font(size: int):
    """Pillow's default font at ``size`` px, loaded once per size (not once per frame)."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """``frame`` with ``lines`` of white text on a dark box in its top-left corner."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    size = max(9, frame.shape[0] // 22)
    font = _font(size)
    draw = ImageDraw.Draw(image, "RGBA")
    pad, step = max(2, size // 3), size + max(1, size // 4)
    width = max(draw.textlength(line, font=font) for line in lines)
    draw.rectangle([0, 0, width + 2 * pad, pad + step * len(lines)], fill=(0, 0, 0, 140))
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * step), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(image)


def _grid(k: int) -> tuple[int, int]:
    """(rows, columns) of the tiles for ``k`` shown envs: 1x1, 1x2, 1x3, 2x2."""
    return (2, 2) if k == 4 else (1, k)


@dataclass(frozen=True)
class Look:
    """How much GL work one frame gets: MSAA samples, the shadow pass, the floor's reflection pass."""

    samples: int
    shadows: bool
    reflection: bool


FULL = Look(samples=4, shadows=True, reflection=True)  # MuJoCo's defaults: what ``rma play`` drew before
FAST = Look(samples=0, shadows=False, reflection=True)  # the default: the same picture for ~3x less work


def render(spec, run: Recording, width: int, height: int, every: int = 1, look: Look = FAST) -> list[np.ndarray]:
    """RGB frames (height, width, 3) of every ``every``-th pose: one tile per shown env, tracking camera, overlay.

    One model, one ``MjData`` and one ``mujoco.Renderer`` serve every frame; a pose costs a
    kinematics pass (what the tracking camera and the scene need, no dynamics) and a draw.
    ``look`` sets the per-frame GL work.  :data:`FAST` skips the shadow pass (the scene's light
    casts no visible shadow: those pixels are identical) and 4x multisampling (edges a little
    harder: ~0.3 of 255 per pixel on average); camera, floor, sky, reflection and overlay are
    those of :data:`FULL`.
    """
    gl.choose()  # before mujoco is imported here
    import mujoco

    from rewardspec.robot.urdf import TRUNK_BODY

    model = scene_model(spec)
    if run.qpos.shape[-1] != model.nq:
        raise RMAError(f"backend qpos has {run.qpos.shape[-1]} values, the render model expects {model.nq}")
    model.vis.quality.offsamples = look.samples
    k = run.qpos.shape[1]
    rows, cols = _grid(k)
    tile_w, tile_h = width // cols, height // rows
    data = mujoco.MjData(model)
    renderer = gl.open_renderer(model, tile_h, tile_w)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING  # lookat follows the trunk's subtree centre of mass
    camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY)
    camera.distance, camera.azimuth, camera.elevation = _CAMERA["distance"], _CAMERA["azimuth"], _CAMERA["elevation"]
    indices = range(0, run.qpos.shape[0], every)
    frames = []
    try:
        with Bar(len(indices), "play: render", unit="frame") as bar:
            for t in indices:
                frame = np.zeros((height, width, 3), dtype=np.uint8)
                for e in range(k):
                    data.qpos[:] = run.qpos[t, e]
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_comPos(model, data)  # subtree_com, which the tracking camera looks at
                    renderer.update_scene(data, camera)
                    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = look.shadows
                    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = look.reflection
                    r, c = divmod(e, cols)
                    frame[r * tile_h:(r + 1) * tile_h, c * tile_w:(c + 1) * tile_w] = _overlay(
                        renderer.render(), _overlay_lines(run, t, e, k))
                frames.append(frame)
                bar.update()
    finally:
        renderer.close()
    return frames


def _overlay_lines(run: Recording, t: int, env: int, shown: int) -> list[str]:
    """The overlay text of pose ``t`` of shown env ``env``: time, forward speed, command, reward."""
    first = f"t {t * run.dt:5.2f} s" + (f"   env {env}" if shown > 1 else "")
    lines = [first, f"speed {run.speed[t, env]:+.2f} m/s"]
    if run.command is not None:
        lines.append(f"cmd {run.command_name} {run.command[t, env]:+.2f}")
    reward = run.reward[t, env]
    lines.append("reward -" if np.isnan(reward) else f"reward {reward:+.2f}/s")
    return lines


def write_video(path: str, frames: list[np.ndarray], fps: float) -> None:
    """``.gif`` with Pillow (each frame its own 256-colour palette), ``.mp4`` with imageio+ffmpeg when available."""
    ext = os.path.splitext(path)[1].lower()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if ext == ".gif":
        from PIL import Image

        # Each frame's 256 colours by the fast octree: ~2 ms a 480x360 frame, where Pillow's default (median cut)
        # takes ~15 ms; the tones differ by ~1 level of 255 on average
        images = [Image.fromarray(f).quantize(256, method=Image.Quantize.FASTOCTREE) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
        return
    try:
        import imageio.v2 as imageio

        imageio.mimwrite(path, frames, fps=fps)
    except Exception as exc:  # noqa: BLE001 - missing package or encoder
        raise RMAError(f"--out {path}: cannot write mp4 here ({type(exc).__name__}: no imageio/ffmpeg "
                       "encoder); use a .gif") from None


def plot_terms(path: str, run: Recording, title: str = "", fmt: str = "png") -> None:
    """An image (``fmt``: png, svg or pdf) of env 0's reward terms (scaled, per second) over the rollout, titled;
    episode ends dashed.  User text is plain text (see :mod:`rma.inspect.curve`); the file is written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rma.inspect.curve import PLAIN_TEXT, save_figure, term_colors, visible

    t = np.arange(run.terms.shape[0]) * run.dt
    with matplotlib.rc_context(PLAIN_TEXT):
        fig, ax = plt.subplots(figsize=(9, 4.5))
        legend = []  # given explicitly: matplotlib would hide a term named '_x'
        for i, (name, color) in enumerate(zip(run.term_names, term_colors(len(run.term_names)), strict=True)):
            legend.append((ax.plot(t, run.terms[:, i], lw=1.2, color=color, label=name)[0], name))
        for j, end in enumerate(t[run.dones]):
            line = ax.axvline(end, color="k", ls="--", lw=0.8)
            legend += [(line, "episode end (env re-spawned)")] if j == 0 else []
        ax.set_xlabel("time (s)")
        ax.set_ylabel("scaled reward term (per s)")
        if title:
            ax.set_title(visible(title), fontsize=9)
        if legend:
            ax.legend(*zip(*legend, strict=True), fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
        fig.tight_layout()
    save_figure(fig, path, fmt)
    plt.close(fig)


def plot_title(spec_path: str, ckpt_path: str, backend: str) -> str:
    """``spec <file> | checkpoint <file> | backend <name>``: the title of every plot of a rollout."""
    return f"spec {os.path.basename(spec_path)} | checkpoint {os.path.basename(ckpt_path)} | backend {backend}"


def record(ckpt_path: str, backend: str, spec_path: str, seconds: float = 5.0, num_envs: int = 1,
           device: str = "cpu", seed: int = 0, commands: dict | None = None, spawn_level: int = 0,
           allow_spec_change: bool = False):
    """Build the env, reset it and roll the checkpoint out for ``seconds``; returns ``(env, Recording)``."""
    if seconds <= 0:
        raise RMAError(f"--seconds {seconds}: must be > 0")
    gl.choose()  # MuJoCo reads MUJOCO_GL when the backend first imports it
    env, policy, _ = prepare(ckpt_path, backend, spec_path, num_envs, device, seed, commands, spawn_level,
                             allow_spec_change)
    env.reset()
    steps = max(1, int(round(seconds / env.dt)))
    return env, rollout(env, policy, steps, shown=min(num_envs, MAX_TILES))


def frame_every(dt: float, fps: float = _FPS_MAX) -> int:
    """Render every n-th pose so the video stays at or below ``fps`` (and GIF's ``_FPS_MAX``)."""
    return max(1, int(round(1.0 / (dt * min(fps, _FPS_MAX)))))


def play(ckpt_path: str, backend: str, spec_path: str, out: str, plot: str | None = None, seconds: float = 5.0,
         num_envs: int = 1, device: str = "cpu", seed: int = 0, commands: dict | None = None,
         spawn_level: int = 0, width: int = 480, height: int = 360, fps: float = _FPS_MAX,
         allow_spec_change: bool = False) -> dict:
    """Render ``seconds`` of the policy to ``out`` (.gif/.mp4) and optionally plot env 0's reward terms."""
    if os.path.splitext(out)[1].lower() not in (".gif", ".mp4") or os.path.isdir(out):
        raise RMAError(f"--out {out}: must be a file name ending in .gif or .mp4")
    plot_format = check_image_out(plot, "--plot") if plot else None  # before the rollout, not after it
    if plot and os.path.realpath(plot) == os.path.realpath(out):
        raise RMAError(f"--plot {plot}: the same file as --out; give the plot its own name")
    if not (16 <= width <= _MAX_PIXELS and 16 <= height <= _MAX_PIXELS):
        raise RMAError(f"--width/--height {width}x{height}: each must be in [16, {_MAX_PIXELS}]")
    if fps <= 0:
        raise RMAError(f"--fps {fps}: must be > 0")
    env, run = record(ckpt_path, backend, spec_path, seconds, num_envs, device, seed, commands, spawn_level,
                      allow_spec_change)
    every = frame_every(env.dt, fps)
    frames = render(env.spec, run, width, height, every)
    write_video(out, frames, fps=1.0 / (env.dt * every))
    if plot:
        plot_terms(plot, run, plot_title(spec_path, ckpt_path, backend), plot_format)
    steps = run.terms.shape[0]
    print(f"rma: wrote {out} ({len(frames)} frames, {steps * env.dt:.1f} s)" + (f" and {plot}" if plot else ""))
    return {"frames": len(frames), "steps": steps, "falls": int(run.dones.sum())}
