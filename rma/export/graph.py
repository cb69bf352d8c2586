"""The exported graphs: the student (history in) or the teacher at nominal factors (one observation in).

Both take *raw* observations: the observation normaliser (and its clip) is part of the graph.
ONNX uses torch's TorchScript-based exporter (``torch.onnx.export(..., dynamo=False)``, opset 17),
which needs only the ``onnx`` package; TorchScript is ``torch.jit.trace``.  Each written file is
loaded back with its own runtime and checked against the torch module before the export succeeds.
"""

from __future__ import annotations

import io
import warnings

import torch
from torch import nn

from rma.errors import RMAError
from rma.learn.models import StudentPolicy

OPSET = 17
CHECK_TOL = 1e-5  # max |exported - torch| on the self-check inputs


class NominalTeacher(nn.Module):
    """The teacher's base policy with z = mu(e_nominal) baked in: ``obs_raw (N, D) -> actions (N, 12)``.

    Not adaptive: it acts as the teacher would on a robot whose env factors are the nominal ones.
    """

    def __init__(self, normalizer: nn.Module, actor_critic, z: torch.Tensor):
        super().__init__()
        self.normalizer = normalizer
        self.actor = actor_critic.actor
        self.register_buffer("z", z.reshape(1, -1).clone())

    def forward(self, obs_raw: torch.Tensor) -> torch.Tensor:
        """``obs_raw`` (N, obs_dim) -> actions (N, num_actions)."""
        obs = self.normalizer(obs_raw)
        return self.actor(torch.cat([obs, self.z.expand(obs.shape[0], -1)], dim=-1))


def deployable(ckpt: dict, nominal_factors: list[float] | None, path: str) -> nn.Module:
    """The module to export, in eval mode on the CPU: the student, or with ``nominal_factors`` (19 raw
    env factors) the teacher at those factors."""
    from rma.learn.checkpoint import build_policy

    model, obs_norm, factor_norm, adaptation = build_policy(ckpt, "cpu", path)
    if nominal_factors is not None:
        with torch.no_grad():
            z = model.latent(factor_norm(torch.tensor([nominal_factors], dtype=torch.float32)))
        return NominalTeacher(obs_norm, model, z).eval()
    return StudentPolicy(obs_norm, adaptation, model).eval()


def example_inputs(shape: list[int], batch: int, seed: int = 0) -> torch.Tensor:
    """``batch`` random raw inputs of ``shape`` (batch axis first) for tracing and the self-check."""
    gen = torch.Generator().manual_seed(seed)
    return torch.randn((batch, *shape[1:]), generator=gen)


def to_torchscript(module: nn.Module, shape: list[int], metadata: dict[str, str]) -> bytes:
    """``torch.jit.trace`` of ``module`` on a ``shape`` input, saved with ``metadata`` as extra files."""
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tracer and deprecation notes would be stray stderr lines
        traced = torch.jit.trace(module, example_inputs(shape, 1), check_trace=True)
        buf = io.BytesIO()
        torch.jit.save(traced, buf, _extra_files={f"{k}.txt": v for k, v in metadata.items()})
        data = buf.getvalue()
        loaded = torch.jit.load(io.BytesIO(data))  # torch 2.13 calls torch.jit deprecated; it still works
    _check(module, lambda x: loaded(x), shape, "torchscript")
    return data


def to_onnx(module: nn.Module, shape: list[int], input_name: str, metadata: dict[str, str]) -> bytes:
    """ONNX (opset 17, dynamic batch axis) of ``module``, with ``metadata`` as model metadata_props."""
    try:
        import onnx
        import onnxruntime
    except ImportError as exc:
        raise RMAError(f"--format onnx needs the deploy extra ({exc.name} is not installed): "
                       "pip install -e '.[deploy]'") from None
    buf = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation note
        torch.onnx.export(module, (example_inputs(shape, 1),), buf, dynamo=False, opset_version=OPSET,
                          input_names=[input_name], output_names=["actions"],
                          dynamic_axes={input_name: {0: "batch"}, "actions": {0: "batch"}})
    proto = onnx.load_from_string(buf.getvalue())
    for key, value in metadata.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(proto)
    data = proto.SerializeToString()
    session = onnxruntime.InferenceSession(data, providers=["CPUExecutionProvider"])
    _check(module, lambda x: torch.from_numpy(session.run(None, {input_name: x.numpy()})[0]), shape, "onnx")
    return data


def _check(module: nn.Module, run, shape: list[int], what: str) -> None:
    """The exported graph must match the torch module on random inputs, batch 1 and a larger batch."""
    for batch in (1, 7):
        x = example_inputs(shape, batch, seed=batch)
        with torch.no_grad():
            diff = float((run(x) - module(x)).abs().max())
        if not diff <= CHECK_TOL:
            raise RMAError(f"{what} export: the written graph differs from the policy by {diff:.3g} "
                           f"(batch {batch}); nothing was written")
