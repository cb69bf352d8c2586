"""Helpers of tests/test_rma_export.py: a small walking spec, tiny checkpoints, rollouts, isolated subprocesses."""

import os
import subprocess
import sys
import zipfile

import torch

from tests.a1_spec_blocks import CONTROL, quadruped_init

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEPLOY_LOOP = os.path.join(ROOT, "bench", "deploy_loop.py")

# Flat-ground velocity tracking with legged_gym's default observation and no randomisation, so that the
# exported model.xml (nominal factors) is exactly what torch_mujoco simulates.
WALK = {
    "name": "export_walk",
    "robot": "a1",
    "episode_s": 4.0,
    "control": dict(CONTROL),
    "init": quadruped_init(dof_pos_noise=0.1, base_yaw_noise=3.14159, base_vel_noise=0.3),
    "commands": {"vel_x": {"range": [-1.0, 1.0]}, "vel_y": {"range": [-0.5, 0.5]},
                 "yaw_rate": {"range": [-1.0, 1.0]}},
    "rewards": {
        "tracking_lin_vel": {"expr": "exp(-(square(commands.vel_x - base_lin_vel.x) + "
                                     "square(commands.vel_y - base_lin_vel.y)) / 0.25)", "scale": 1.0},
        "tracking_ang_vel": {"expr": "exp(-square(commands.yaw_rate - base_ang_vel.z) / 0.25)", "scale": 0.5},
        "lin_vel_z": {"expr": "square(base_lin_vel.z)", "scale": -2.0},
        "action_rate": {"expr": "sum(square(actions - last_actions))", "scale": -0.01},
    },
    "terminations": {"fallen": {"expr": "-projected_gravity.z < 0.5 or base_height < 0.15"}},
    "terrain": {"type": "plane", "curriculum": False},
}
SMALL = ["model.actor_hidden=[64, 64]", "model.critic_hidden=[64, 64]", "model.encoder_hidden=[32]"]

# Runs a script with rewardspec and rma made unimportable (None in sys.modules fails every import of them).
_BLOCK = ("import runpy, sys\n"
          "for name in ('rewardspec', 'rma'):\n"
          "    sys.modules[name] = None\n"
          "sys.argv = sys.argv[1:]\n"
          "runpy.run_path(sys.argv[0], run_name='__main__')\n")


def run_isolated(script: str, *args: str, cwd: str) -> subprocess.CompletedProcess:
    """``python script args`` in ``cwd`` with rewardspec and rma unimportable; output captured."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", _BLOCK, script, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def flip_bit(src: str, dst: str) -> None:
    """Copy checkpoint ``src`` to ``dst`` with one bit flipped inside its largest tensor's data."""
    with zipfile.ZipFile(src) as archive:
        member = max(archive.infolist(), key=lambda i: i.file_size)
    data = bytearray(open(src, "rb").read())
    # the member's data follows its 30-byte local header, file name and extra field
    name_len = int.from_bytes(data[member.header_offset + 26:member.header_offset + 28], "little")
    extra_len = int.from_bytes(data[member.header_offset + 28:member.header_offset + 30], "little")
    start = member.header_offset + 30 + name_len + extra_len
    data[start + member.file_size // 2] ^= 0x04
    open(dst, "wb").write(bytes(data))


def record_histories(ckpt_path: str, spec_path: str, num_envs: int, steps: int):
    """Observation histories (num_envs * steps, T, D) that ``rma eval`` feeds the student on torch_mujoco."""
    from rma.inspect.evaluate import prepare

    env, policy, _ = prepare(ckpt_path, "torch_mujoco", spec_path, num_envs, "cpu", seed=3)
    env.reset()
    out = []
    for _ in range(steps):
        out.append(env.history.clone())
        env.step(policy(env))
    return torch.cat(out)
