"""The report of bench/brax_peer.py: ``brax_peer.md``'s side-by-side table (:func:`markdown`) of the report dict
:func:`brax_peer.run` fills, the number formats the runs print too, and the versions it ran on (:func:`versions`;
device and commit come from ``bench_common.py``)."""

from __future__ import annotations

from bench_common import fmt_rate


def fmt_falls_tracking(m: dict) -> str:
    """An eval's fall rate and tracking error: ``0.39 % falls, 0.072 m/s``."""
    fr, tr = m.get("fall_rate"), m.get("tracking_error")
    return f"{'–' if fr is None else f'{100 * fr:.2f} %'} falls, {'–' if tr is None else f'{tr:.3f}'} m/s"


def fmt_short(m: dict) -> str:
    """:func:`fmt_falls_tracking` and the episode reward: the line the runs print after each eval."""
    reward = m.get("episode_reward")
    return f"{fmt_falls_tracking(m)}, episode reward {'–' if reward is None else f'{reward:.3f}'}"


def _eval_cell(m) -> str:
    if not m:
        return "–"
    if "error" in m:
        return "error"
    return f"{fmt_falls_tracking(m)} ({m.get('num_envs', '?')} x {m.get('seconds', '?')} s)"


def markdown(report: dict) -> str:
    c = report["config"]
    lines = [f"## A peer, side by side: Brax PPO vs rma train ({report['spec']})", "",
             f"Device: {report['device']}; {report['date']}; commit {report['commit']}; brax {report['brax_version']}.",
             "", f"```\n{report['command']}\n```", "",
             "| trainer | env steps | env steps/s (whole iterations, JIT excluded) | first iteration / epoch (JIT) "
             "| env steps to target (eval curve) | final eval: falls, tracking | rma eval |",
             "|---|---|---|---|---|---|---|"]
    for name in ("rma", "brax"):
        s = report.get(name) or {}
        first = s.get("first_iteration_s") if name == "rma" else s.get("first_epoch_s")
        first_txt = "–" if first is None else (f"{first:.1f} s" if name == "rma" else
                                              f"{first:.1f} s ({s.get('first_epoch_iterations')} iterations)")
        target = s.get("env_steps_to_target")
        pts = len(s.get("eval_curve") or [])
        tgt = (fmt_rate(target) if target is not None else "not reached") + f" ({pts} points)"
        steps = fmt_rate(s.get("env_steps")) + (" (deadline)" if s.get("stopped") == "deadline" else "")
        lines.append(f"| {'rma train' if name == 'rma' else 'brax ppo.train'} | {steps} | "
                     f"{fmt_rate(s.get('train_steps_per_s'))} | {first_txt} | {tgt} | "
                     f"{_eval_cell(s.get('final_eval'))} | {_eval_cell(s.get('rma_eval')) if name == 'rma' else '–'} |")
    r = report.get("rma") or {}
    lines += ["", f"Target: eval fall rate <= {100 * c['target_falls']:g} % and tracking error <= "
              f"{c['target_tracking']:g} m/s, by one evaluator for both (rma eval's metric definitions over the "
              f"project's MJX episode, deterministic actions, {c['curve_eval_envs']} robots x "
              f"{c['curve_eval_seconds']:g} s per curve point, {c['final_eval_envs']} x {c['final_eval_seconds']:g} s "
              "final). rma's training metrics (metrics.csv, stochastic policy, falls / ended episodes) "
              + (f"first meet it at {fmt_rate(r['training_metrics_at_target'])} env steps."
                 if r.get("training_metrics_at_target") else "never meet it.")
              + " Brax: same PPO hyper-parameters as far as brax allows (JSON `brax.hyperparameters`), "
              f"time-outs `{c['time_out']}`, {report.get('brax', {}).get('epochs', '?')} epochs."]
    for name in ("rma", "brax"):
        curve = (report.get(name) or {}).get("eval_curve") or []
        if curve:
            pts = "; ".join(f"{fmt_rate(p['env_steps'])}: {fmt_falls_tracking(p)}" for p in curve)
            lines.append(f"{name} curve: {pts}.")
    return "\n".join(lines) + "\n"


def versions() -> dict:
    """Versions of what the two trainers run on (the GPU image brings its own flax / optax / jax)."""
    from importlib import metadata

    out = {}
    for name in ("brax", "flax", "optax", "orbax-checkpoint", "jax", "jaxlib", "mujoco", "mujoco-mjx", "torch"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
