"""``rma export CKPT_OR_RUN --format onnx|torchscript --out DIR``: a policy file and its manifest.

Writes ``DIR/policy.onnx`` or ``DIR/policy.pt`` and ``DIR/policy.json`` (:mod:`rma.export.manifest`),
and with ``with_model`` the MuJoCo model the policy was trained on (``DIR/model.xml``; the training
model has no mesh assets, so the file is self-contained).  The student is exported by default:
raw observation history (1, T, obs_dim), newest last, in; action (1, 12) out.  A teacher needs the
env factors, which a robot cannot measure, so it is refused unless ``teacher_nominal``: z is then
baked from the nominal factors (the centre of the spec's randomisation box) and the input is the
single observation (1, obs_dim); that policy does not adapt.  See ``docs/deploy.md``.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile

from rma.errors import RMAError

FORMATS = {"onnx": "policy.onnx", "torchscript": "policy.pt"}
OUTPUTS = (*FORMATS.values(), "policy.json", "model.xml")  # every name an export may write


def export(ckpt_path: str, fmt: str, out_dir: str, *, spec_path: str = "", teacher_nominal: bool = False,
           with_model: bool = False, force: bool = False) -> list[str]:
    """Export the checkpoint (file or run directory) to ``out_dir``; returns the paths written.

    Every bad input is a one-line :class:`RMAError`, raised before anything is written.
    """
    from rma.collect.build import load_spec
    from rma.export import graph, manifest
    from rma.learn import checkpoint
    from rma.rundir import atomic_write

    if fmt not in FORMATS:
        raise RMAError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    _check_out_dir(out_dir, force)
    path = os.path.join(ckpt_path, "checkpoints", "latest.pt") if os.path.isdir(ckpt_path) else ckpt_path
    ckpt = checkpoint.load(path)
    _check_archive(path)
    if ckpt["kind"] == "teacher" and not teacher_nominal:
        raise RMAError(f"checkpoint {path} is a teacher: it reads env factors a robot cannot measure; train its "
                       f"student first (rma train --phase student --teacher {path} --spec SPEC) and export that, "
                       f"or pass --teacher-nominal for a non-adaptive policy with z fixed at the nominal factors")
    if not spec_path and not os.path.isfile(ckpt["config"].get("spec", "")):
        raise RMAError(f"checkpoint {path}: its spec {ckpt['config'].get('spec')!r} is not a file here; pass --spec")
    spec_path = spec_path or ckpt["config"]["spec"]
    spec, compiled = load_spec(spec_path)
    layout = _check_layout(ckpt, spec, compiled, path)
    nominal = _nominal_factors(spec) if teacher_nominal else None
    kind = "teacher_nominal" if teacher_nominal else "student"
    doc = manifest.build(spec, ckpt, layout, kind=kind, runtime=fmt, policy_file=FORMATS[fmt], ckpt_path=path,
                         ckpt_sha=manifest.sha256_file(path), spec_path=spec_path, nominal=nominal)

    module = graph.deployable(ckpt, list(nominal.values()) if nominal else None, path)
    shape, name = doc["policy"]["input"]["shape"], doc["policy"]["input"]["name"]
    meta = {"rma_format": manifest.FORMAT, "rma_format_version": str(manifest.FORMAT_VERSION), "kind": kind,
            "spec_sha256": doc["spec"]["sha256"], "checkpoint_sha256": doc["checkpoint"]["sha256"]}
    data = graph.to_onnx(module, shape, name, meta) if fmt == "onnx" else graph.to_torchscript(module, shape, meta)
    files = {FORMATS[fmt]: data}
    if with_model:
        from rewardspec.robot import a1

        xml = a1.build_spec(spec.terrain, control=spec.control).to_xml().encode()
        files["model.xml"] = xml
        doc["model"] = {"file": "model.xml", "sha256": _sha(xml), "actuators": "torque: ctrl = N*m, unlimited; "
                        "the loop applies control.law", "assets": []}
    doc["policy"]["sha256"] = _sha(data)
    files["policy.json"] = (json.dumps(doc, indent=2) + "\n").encode()

    written = []
    for fname, blob in files.items():  # every file complete or absent (atomic replace)
        target = os.path.join(out_dir, fname)
        atomic_write(target, lambda fh, blob=blob: fh.write(blob))
        written.append(target)
    return written


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _check_out_dir(out_dir: str, force: bool) -> None:
    """``out_dir`` must be a directory (or absent) holding none of the export's file names, unless ``force``."""
    if not out_dir:
        raise RMAError("--out DIR is required")
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise RMAError(f"--out {out_dir}: exists and is not a directory")
    taken = [n for n in OUTPUTS if os.path.exists(os.path.join(out_dir, n))]
    if taken and not force:
        raise RMAError(f"--out {out_dir}: already holds {', '.join(taken)}; pass --force to overwrite")


def _check_archive(path: str) -> None:
    """Every member of the checkpoint's zip archive must pass its CRC-32 (torch.load does not check them)."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise RMAError(f"checkpoint {path}: corrupt archive ({str(exc)[:120]})") from None
    if bad is not None:
        raise RMAError(f"checkpoint {path}: corrupt: archive member {bad} fails its CRC-32 check "
                       f"(a flipped bit or a damaged copy); re-copy it")


def _check_layout(ckpt: dict, spec, compiled, path: str):
    """The spec's observation must be the checkpoint's: same commands and the recorded layout."""
    if spec.robot != "a1":
        raise RMAError(f"spec {spec.name}: robot {spec.robot!r}; export knows the a1 only")
    layout = [tuple(e) for e in compiled.observation_layout]
    if list(ckpt["commands"]) != list(spec.commands):
        raise RMAError(f"{path}: trained with commands {ckpt['commands']}, spec {spec.name} has {list(spec.commands)}")
    recorded = ckpt.get("obs_layout")
    if recorded is not None and [list(e) for e in recorded] != [list(e) for e in layout]:
        raise RMAError(f"{path}: trained on the observation layout {[e[0] for e in recorded]} "
                       f"(names, sizes, scales, noise); spec {spec.name}'s differs: {[e[0] for e in layout]}")
    if compiled.observation_size != ckpt["obs_dim"]:
        raise RMAError(f"{path}: obs_dim {ckpt['obs_dim']}, spec {spec.name} gives {compiled.observation_size}")
    return layout


def _nominal_factors(spec) -> dict[str, float]:
    """The nominal env factors by name: the centre of every randomisation range (friction times the terrain's)."""
    from rewardspec.backends._common import nominal_env_factors
    from rewardspec.state import ENV_FACTOR_NAMES

    return dict(zip(ENV_FACTOR_NAMES, nominal_env_factors(spec.randomization, spec.terrain).tolist(), strict=True))
