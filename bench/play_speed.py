"""``rma play``'s speed on the CPU: the old renderer vs the new one, same rollout, same frames, one run.

One checkpoint is rolled out once (``rma.inspect.play.record``: 1 env, ``--seconds``
of simulated time on ``--backend``); then, alternating over ``--rounds``
rounds so that load on a shared machine hits both alike, the same poses are
rendered and written as a GIF:

* **old**: the loop ``rma play`` ran before issue 19 (copied below): MuJoCo's
  default look (4x MSAA, the shadow pass, the floor's reflection) and Pillow's
  font loaded for every frame's overlay;
* **new**: :func:`rma.inspect.play.render` with its default :data:`rma.inspect.play.FAST` look.

Each side writes its GIF as it did: old with Pillow's own palette step
(median cut), new with :func:`rma.inspect.play.write_video` (the fast octree).

Times are this process's CPU time (``time.process_time``: the software GL
rasteriser's threads included, other programs not) and wall time; the ratio
is old / new of the medians.  The rollout (shared by both) is timed once and
counted into each side's total "play" time as well.  ``--png`` saves one frame
of each side by side, to see that the scene is the same.

    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false \\
        python bench/play_speed.py [--checkpoint policies/a1_flat_walk.pt] [--spec specs/a1_flat_walk.yaml] \\
        [--backend torch_mujoco] [--seconds 3] [--width 480] [--height 360] [--rounds 2] [--png FILE]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import time

if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    _FLAG = " --xla_cpu_enable_concurrency_optimized_scheduler=false"  # JAX hangs on this CPU without it
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + _FLAG

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from rma.inspect import gl, play  # noqa: E402


def old_overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """The overlay as drawn before: the font is loaded again for every frame."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    size = max(9, frame.shape[0] // 22)
    try:
        font = ImageFont.load_default(size=size)
    except (TypeError, OSError):
        font = ImageFont.load_default()
    draw = ImageDraw.Draw(image, "RGBA")
    pad, step = max(2, size // 3), size + max(1, size // 4)
    width = max(draw.textlength(line, font=font) for line in lines)
    draw.rectangle([0, 0, width + 2 * pad, pad + step * len(lines)], fill=(0, 0, 0, 140))
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * step), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(image)


def old_render(spec, run, width: int, height: int, every: int = 1) -> list[np.ndarray]:
    """``rma.inspect.play.render`` before issue 19: MuJoCo's default look, tiles copied into the frame afterwards."""
    gl.choose()
    import mujoco

    from rewardspec.robot.urdf import TRUNK_BODY

    model = play.scene_model(spec)
    k = run.qpos.shape[1]
    rows, cols = play._grid(k)
    tile_w, tile_h = width // cols, height // rows
    data = mujoco.MjData(model)
    renderer = gl.open_renderer(model, tile_h, tile_w)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY)
    camera.distance, camera.azimuth, camera.elevation = (play._CAMERA[key] for key in
                                                        ("distance", "azimuth", "elevation"))
    frames = []
    try:
        for t in range(0, run.qpos.shape[0], every):
            tiles = []
            for e in range(k):
                data.qpos[:] = run.qpos[t, e]
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                renderer.update_scene(data, camera)
                tiles.append(old_overlay(renderer.render(), play._overlay_lines(run, t, e, k)))
            frame = np.zeros((height, width, 3), dtype=np.uint8)
            for e, tile in enumerate(tiles):
                r, c = divmod(e, cols)
                frame[r * tile_h:(r + 1) * tile_h, c * tile_w:(c + 1) * tile_w] = tile
            frames.append(frame)
    finally:
        renderer.close()
    return frames


def old_write_gif(path: str, frames: list[np.ndarray], fps: float) -> None:
    """The GIF as written before: Pillow converts every RGB frame to its palette itself (median cut)."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)


def timed(fn):
    """``(result, cpu seconds, wall seconds)`` of ``fn()``."""
    cpu, wall = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - cpu, time.perf_counter() - wall


def main() -> None:
    """Roll out once, render + write the GIF the old and the new way in alternating rounds, print the ratios."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=str(ROOT / "policies" / "a1_flat_walk.pt"))
    ap.add_argument("--spec", default=str(ROOT / "specs" / "a1_flat_walk.yaml"))
    ap.add_argument("--backend", default="torch_mujoco")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--png", default=None, help="save the first moving frame, old | new, to this file")
    args = ap.parse_args()
    os.environ.setdefault("RMA_PROGRESS", "0")

    (env, run), sim_cpu, sim_wall = timed(lambda: play.record(args.checkpoint, args.backend, args.spec,
                                                              args.seconds))
    every = play.frame_every(env.dt)
    fps = 1.0 / (env.dt * every)
    sides = {"old": lambda: old_render(env.spec, run, args.width, args.height, every),
             "new": lambda: play.render(env.spec, run, args.width, args.height, every)}
    times = {name: {"cpu": [], "wall": []} for name in sides}
    last = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name, draw in sides.items():
                def render_and_write(draw=draw, name=name):
                    frames = draw()
                    write = old_write_gif if name == "old" else play.write_video
                    write(os.path.join(tmp, f"{name}.gif"), frames, fps)
                    return frames

                last[name], cpu, wall = timed(render_and_write)
                times[name]["cpu"].append(cpu)
                times[name]["wall"].append(wall)
    frames = len(last["new"])
    print(f"rma play speed: {args.checkpoint} on {args.backend}, {args.spec}, 1 env, {args.seconds:g} s simulated, "
          f"{frames} frames at {args.width}x{args.height}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, "
          f"{args.rounds} rounds")
    print(f"  rollout (shared):  cpu {sim_cpu:6.1f} s   wall {sim_wall:6.1f} s")
    med = {name: {k: statistics.median(v) for k, v in t.items()} for name, t in times.items()}
    for name in sides:
        m = med[name]
        print(f"  {name} render+gif:    cpu {m['cpu']:6.1f} s   wall {m['wall']:6.1f} s   "
              f"({m['cpu'] * 1000 / frames:5.1f} ms cpu/frame; whole play {(sim_wall + m['wall']) / args.seconds:5.1f}x"
              " slower than real time, wall)")
    for clock in ("cpu", "wall"):
        render_ratio = med["old"][clock] / med["new"][clock]
        sim = sim_cpu if clock == "cpu" else sim_wall
        play_ratio = (sim + med["old"][clock]) / (sim + med["new"][clock])
        print(f"  speed-up ({clock}): render+gif {render_ratio:.2f}x, whole play (rollout included) {play_ratio:.2f}x")
    diff = np.abs(np.stack(last["old"]).astype(float) - np.stack(last["new"])).mean()
    print(f"  mean |old - new| pixel difference: {diff:.2f} of 255")
    if args.png:
        from PIL import Image

        t = min(len(frames_ := last["new"]) - 1, 10)
        Image.fromarray(np.concatenate([last["old"][t], frames_[t]], axis=1)).save(args.png)
        print(f"  wrote {args.png} (frame {t}: old | new)")


if __name__ == "__main__":
    main()
