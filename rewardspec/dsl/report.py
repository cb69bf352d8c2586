"""The human-readable summary ``rewardspec compile`` prints: terms, init, commands, observation, metrics, notes."""

from __future__ import annotations

from rewardspec.dsl.errors import excerpt
from rewardspec.dsl.ir import CommandRef, FieldRef, render, walk


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = []
    for j, r in enumerate(rows):
        out.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if j == 0:
            out.append("  ".join("-" * w for w in widths))
    return out


def _reads(node) -> str:
    names = []
    for n in walk(node):
        name = n.name if isinstance(n, FieldRef) else f"commands.{n.name}" if isinstance(n, CommandRef) else None
        if name and name not in names:
            names.append(name)
    return ", ".join(names) or "-"


def summary(spec, compiled) -> str:
    """Multi-line text: the reward and termination tables, init and commands, then notes."""
    lines = [f"spec {spec.name} ({excerpt(spec.source, 1000)}), target {compiled.target}, robot {spec.robot}, "
             f"terrain {spec.terrain.type}, episode {spec.episode_s:g} s, dt {spec.control.dt:g} s", ""]
    rows = [("reward", "scale", "expression", "reads")]
    for name, t in spec.rewards.items():
        node = compiled.ir["rewards"][name]
        scale = f"{t.scale:g}" + ("  (off)" if t.scale == 0 else "")
        rows.append((name, scale, render(node), _reads(node)))
    lines += _table(rows)
    if spec.terminations:
        lines.append("")
        rows = [("termination", "expression", "reads")]
        rows += [(n, render(compiled.ir["terminations"][n]), _reads(compiled.ir["terminations"][n]))
                 for n in spec.terminations]
        lines += _table(rows)
    init = spec.init
    z = "auto" if init.base_pos[2] is None else f"{init.base_pos[2]:g}"
    lines += ["", "init:",
              f"  base_quat wxyz ({', '.join(f'{x:.4f}' for x in init.base_quat_wxyz)}), "
              f"base_pos ({init.base_pos[0]:g}, {init.base_pos[1]:g}, {z})",
              "  joints " + ", ".join(f"{j} {v:g}" for j, v in init.joints.items())]
    if spec.commands:
        lines.append("commands:")
        lines += [f"  {c.name}: uniform [{c.range[0]:g}, {c.range[1]:g}], resampled every {c.resample_s:g} s"
                  for c in spec.commands.values()]
    lines.append(f"observation: {compiled.observation_size} values: " + ", ".join(
        f"{name} {size}" + (f" *{scale:g}" if scale != 1.0 else "") + (f" ~{noise:g}" if noise else "")
        for name, size, scale, noise in compiled.observation_layout))
    lines.append("metrics: " + ", ".join(f"{n} = {render(node)}" for n, node in compiled.ir["metrics"].items()))
    lines.append(f"state fields read: {', '.join(sorted(compiled.fields))}")
    for note in spec.notes:
        lines.append(f"note: {excerpt(note, 1000)}")  # control and bidi characters shown escaped
    return "\n".join(lines)
