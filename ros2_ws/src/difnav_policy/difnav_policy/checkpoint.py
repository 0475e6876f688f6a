"""Save and load DifNav checkpoints.

A checkpoint is a torch file holding a dict: format tag and version, the config dict, the
trainable state_dict (the frozen encoders are rebuilt from their wheels and are not stored),
the action stats (also in the state_dict as buffers), library versions and `extra` (e.g. the
trainer's state). Loading checks each of these and raises CheckpointError naming the file.

Every checkpoint this project has written is format version 1; older ones store config keys
that have since been removed, which loading maps with the legacy-key shim (legacy_config): a
checkpoint that uses an experiment lever or a diagnosis control is refused here with a pointer to
research/, whose policy class loads it (load_checkpoint's policy_class).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from difnav_common.observation import ObservationSpec

from .model.config import DifNavConfig
from .model.policy import DifNavPolicy

FORMAT = "difnav-checkpoint"
FORMAT_VERSION = 1
DIFNAV_VERSION = "0.1.0"


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, unreadable or does not fit this code."""


def save_checkpoint(path, policy: DifNavPolicy, extra: dict[str, Any] | None = None) -> Path:
    path = Path(path)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "difnav_version": DIFNAV_VERSION,
        "torch_version": str(torch.__version__),
        "config": policy.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in policy.state_dict().items()},
        "action_stats": {"min": policy.action_min.detach().cpu(), "max": policy.action_max.detach().cpu()},
        "extra": dict(extra or {}),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def _read_payload(path: Path, config_class: type = DifNavConfig) -> tuple[dict[str, Any], DifNavConfig]:
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a DifNav checkpoint (format tag {FORMAT!r} missing)")
    version = payload.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {version}, this code reads {FORMAT_VERSION}")
    for key in ("config", "state_dict"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint lacks {key!r}")
    try:
        config = config_class.from_stored(payload["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: incompatible config: {exc}") from exc
    return payload, config


def read_checkpoint_config(path, config_class: type = DifNavConfig) -> DifNavConfig:
    """The config of a checkpoint without building the policy (e.g. to set up a simulator)."""
    return _read_payload(Path(path), config_class)[1]


def observation_spec(config: DifNavConfig) -> ObservationSpec:
    """The observation a policy of this config expects (its checkpoint stores the config): its
    num_views, its RGB resolution rgb_hw (the one evaluation renders at; the agent resizes other
    resolutions, and depth to depth_hw) and its max_depth. The config has no field of view: the
    spec's default, the simulator's 90 degrees, which evaluation and DAgger always render."""
    return ObservationSpec(num_views=config.num_views, height=config.rgb_hw[0],
                           width=config.rgb_hw[1], max_depth=config.max_depth)


def read_checkpoint_observation(path) -> ObservationSpec:
    """The ObservationSpec a checkpoint expects, without building the policy."""
    return observation_spec(read_checkpoint_config(path))


def load_checkpoint(path, map_location="cpu", policy_class: type = DifNavPolicy) -> tuple[DifNavPolicy, dict[str, Any]]:
    """(policy, extra) of a checkpoint file, built as policy_class (DifNavPolicy; research/ passes
    its subclass) from the stored config read into policy_class.config_class."""
    path = Path(path)
    payload, config = _read_payload(path, policy_class.config_class)
    try:
        policy = policy_class(config)
    except (ValueError, ImportError, OSError) as exc:
        raise CheckpointError(f"{path}: cannot build the policy of this config: {exc}") from exc
    state = payload["state_dict"]
    own = policy.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if missing or unexpected:
        raise CheckpointError(
            f"{path}: weights do not fit the config: missing {missing[:5]} ({len(missing)}), "
            f"unexpected {unexpected[:5]} ({len(unexpected)})"
        )
    wrong = [f"{k}: {tuple(v.shape)} vs {tuple(own[k].shape)}" for k, v in state.items() if v.shape != own[k].shape]
    if wrong:
        raise CheckpointError(f"{path}: shape mismatch (checkpoint vs config): {wrong[:5]}")
    policy.load_state_dict(state, strict=True)
    policy.to(map_location if isinstance(map_location, (str, torch.device)) else "cpu")
    policy.eval()
    extra = dict(payload.get("extra") or {})
    extra.setdefault("versions", {"difnav": payload.get("difnav_version"), "torch": payload.get("torch_version")})
    return policy, extra
