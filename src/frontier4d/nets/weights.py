"""Weight files of the frontier networks: safetensors + a ``.json`` sidecar naming the format and the
net config (:func:`save_net_weights` / :func:`load_net_weights`), the shipped weights' folder
(:data:`WEIGHTS_DIR`), what a ``checkpoint=`` argument names (:func:`resolve_weights`) and the torch
device (:func:`resolve_device`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.nets import (
    FrontierQNet,
    NetConfig,
)
from frontier4d.runs import atomic_write_text

WEIGHTS_FORMAT = "frontier4d-dgcnn-v1"
WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
"""Where shipped weights live (``frontier4d/weights/<algo>.safetensors`` + ``.json``)."""


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ConfigError(f"device must be auto, cpu or cuda, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("device cuda requested but torch.cuda.is_available() is False")
    return torch.device(device)


def save_net_weights(net: torch.nn.Module, path: str | Path, fmt: str) -> None:
    """``path`` (.safetensors, written atomically) + sidecar ``.json`` with ``fmt`` and ``net.config``."""
    path = Path(path)
    state = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
    tmp = path.with_name(path.name + ".tmp")
    save_file(state, str(tmp), metadata={"format": fmt})
    os.replace(tmp, path)
    atomic_write_text(
        path.with_suffix(".json"), json.dumps({"format": fmt, "net_config": net.config.to_dict()}, indent=2)
    )


def load_net_weights(
    path: str | Path, fmt: str, net_cls: type, config_cls: type, device: str | torch.device = "cpu"
) -> torch.nn.Module:
    """Rebuild ``net_cls(config)`` from :func:`save_net_weights` output; any problem: CheckpointError."""
    path = Path(path)
    side = path.with_suffix(".json")
    if not path.is_file():
        problem = "is a folder, not a .safetensors file" if path.is_dir() else "does not exist"
        raise CheckpointError(f"checkpoint {path} {problem}")
    if not side.is_file():
        raise CheckpointError(f"checkpoint {path} has no sidecar {side.name} naming its net config")
    try:
        meta = json.loads(side.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"checkpoint sidecar {side} is unreadable: {exc}") from exc
    if not isinstance(meta, dict):
        raise CheckpointError(
            f"checkpoint sidecar {side} is not a sidecar (a JSON object with format and net_config), "
            f"got a {type(meta).__name__}"
        )
    fmt_found = meta.get("format")
    if fmt_found != fmt:
        raise CheckpointError(f"checkpoint {path}: format {fmt_found!r}, expected {fmt!r}")
    try:
        cfg = config_cls.from_dict(meta.get("net_config"))
    except ConfigError as exc:
        raise CheckpointError(f"checkpoint sidecar {side}: {exc}") from exc
    except (ValueError, TypeError) as exc:  # a field value the config's own checks do not reach
        raise CheckpointError(
            f"checkpoint sidecar {side}: its net_config is not a valid {config_cls.__name__} ({exc})"
        ) from exc
    net = net_cls(cfg)
    try:
        state = load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types
        raise CheckpointError(f"checkpoint {path} is not a readable safetensors file: {exc}") from exc
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = " ".join(str(exc).strip().splitlines()[:3])
        raise CheckpointError(
            f"checkpoint {path} does not match its net config (wrong architecture): {first}"
        ) from exc
    return net.to(torch.device(device)).eval()


def resolve_weights(checkpoint: str | Path | None, shipped: Path, final_name: str, algo: str) -> Path:
    """The ``.safetensors`` file a ``checkpoint`` argument names: None = the shipped weights; a run
    folder (its final ``final_name``, else its latest checkpoint); a checkpoint folder; or a file."""
    if checkpoint is None:
        if not shipped.is_file():
            raise CheckpointError(
                f"no trained weights of the {algo} policy are shipped ({shipped} does not exist); "
                f"train them with `frontier4d train --algo {algo} --out RUN` and pass "
                f"checkpoint=RUN/{final_name} (--checkpoint on the command line)"
            )
        return shipped
    p = Path(checkpoint)
    if p.is_dir():
        for name in (final_name, "model.safetensors"):
            if (p / name).is_file():
                return p / name
        latest = p / "checkpoints" / "latest.json"
        if latest.is_file():
            try:
                name = json.loads(latest.read_text())["checkpoint"]
            except (ValueError, KeyError, TypeError) as exc:
                why = f"no key {exc}" if isinstance(exc, KeyError) else exc
                raise CheckpointError(f"{latest} is unreadable: {why}") from exc
            return p / "checkpoints" / name / "model.safetensors"
        raise CheckpointError(
            f"{p} holds no {algo} weights ({final_name}, model.safetensors or checkpoints/latest.json)"
        )
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p} does not exist")
    return p


def save_policy_weights(net: FrontierQNet, path: str | Path) -> None:
    """Weights as ``path`` (.safetensors) + a sidecar ``.json`` naming the net config (``dgcnn`` reads it)."""
    save_net_weights(net, path, WEIGHTS_FORMAT)


def load_policy_weights(path: str | Path, device: str | torch.device = "cpu") -> FrontierQNet:
    """Rebuild the net from :func:`save_policy_weights` output; every problem is a CheckpointError."""
    return load_net_weights(path, WEIGHTS_FORMAT, FrontierQNet, NetConfig, device)
