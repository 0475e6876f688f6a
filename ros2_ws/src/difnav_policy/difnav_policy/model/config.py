"""Configuration of the DifNav policy: one dataclass, two presets, dict round trip."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

RGB_ENCODERS = ("efficientnet_lite0", "clip")
DEPTH_ENCODERS = ("cnn", "resnet50")
HISTORY_FORMS = ("latest", "sparse", "current_only")
ACTION_HEADS = ("diffusion", "regression", "discrete")
STOP_MODES = ("distance", "classification", "weighted_classification")
SAMPLE_SELECTIONS = ("medoid", "first", "random")
SCHEDULERS = ("ddpm", "ddim")
RGB_NORMALISATIONS = ("efficientnet_lite", "imagenet")


@dataclass
class DifNavConfig:
    # Observation (what a checkpoint expects from the simulator or robot).
    num_views: int = 12
    rgb_hw: tuple[int, int] = (128, 128)
    depth_hw: tuple[int, int] = (128, 128)
    max_depth: float = 10.0

    # Frozen RGB encoder. EfficientNet-Lite0 was trained (TF reference) on inputs scaled by
    # (x - 127) / 128; on a test photograph that scaling gives a more confident, same top-1
    # ImageNet class than the usual ImageNet mean/std, so it is the default.
    rgb_encoder: str = "efficientnet_lite0"
    rgb_input_size: int = 128
    rgb_normalisation: str = "efficientnet_lite"
    clip_model_name: str = "ViT-B-32"
    clip_weights: str | None = None

    # Depth: "cnn" is a small CNN trained with the policy on depth resized to depth_input_size
    # and divided by max_depth; "resnet50" is a frozen ResNet-50 loaded from depth_weights.
    depth_encoder: str = "cnn"
    depth_input_size: int = 64
    depth_cnn_channels: tuple[int, ...] = (16, 32, 64, 128)
    depth_weights: str | None = None

    # Instruction: frozen MiniLM-L6 token states, then trainable layers.
    max_instruction_tokens: int = 80
    instruction_layers: int = 2

    # State encoder.
    hidden_size: int = 256
    num_heads: int = 4
    panorama_layers: int = 2
    cross_modal_layers: int = 2
    dropout: float = 0.1
    history_len: int = 3
    history_form: str = "latest"
    sparse_stride: int = 4
    max_step_embedding: int = 100
    # Not in the paper: add the episode's progress (decisions and path length so far) to the
    # current trajectory token. The paper's state only sees the last history_len points, so its
    # distance head must judge from the images alone how far along the instruction it is.
    episode_progress: bool = False
    # Diagnosis only, not DifNav: the goal vector in the agent frame is added to the current
    # trajectory token (a point-goal policy). It separates control from language grounding: a
    # point-goal policy that fails points at the motion, the labels or the training, not language.
    privileged_goal: bool = False

    # Action: next waypoint(s) (dx, dy) in the agent frame, metres.
    action_head: str = "diffusion"
    horizon: int = 1
    waypoint_spacing: float = 0.5
    down_dims: tuple[int, ...] = (64, 128, 256)
    diffusion_step_embed_dim: int = 128
    unet_kernel_size: int = 3
    unet_groups: int = 8
    num_train_timesteps: int = 10
    scheduler: str = "ddpm"
    num_inference_steps: int = 10
    num_samples: int = 8
    sample_selection: str = "medoid"
    regression_hidden: int = 256
    # action_head "discrete": the CMA-style low-level baseline (STOP / FORWARD / TURN_LEFT /
    # TURN_RIGHT, VLN-CE's step sizes) instead of a waypoint; its classifier uses regression_hidden.
    forward_step_m: float = 0.25
    turn_angle_deg: float = 15.0

    # Distance / stop head. Target = clip(geodesic distance / distance_norm_m, 0, 1); stop when
    # the predicted normalised distance < stop_threshold (0.15 * 10 m = 1.5 m: half the 3 m
    # success radius, so a prediction error up to 1.5 m still stops inside it).
    stop_mode: str = "distance"
    distance_norm_m: float = 10.0
    stop_threshold: float = 0.15
    stop_probability: float = 0.5
    stop_pos_weight: float = 10.0
    distance_mlp: tuple[int, ...] = (64, 16)
    distance_loss_weight: float = 1e-4

    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rgb_hw = tuple(int(x) for x in self.rgb_hw)
        self.depth_hw = tuple(int(x) for x in self.depth_hw)
        self.depth_cnn_channels = tuple(int(x) for x in self.depth_cnn_channels)
        self.down_dims = tuple(int(x) for x in self.down_dims)
        self.distance_mlp = tuple(int(x) for x in self.distance_mlp)
        self.validate()

    def validate(self) -> None:
        choices = {
            "rgb_encoder": RGB_ENCODERS,
            "depth_encoder": DEPTH_ENCODERS,
            "history_form": HISTORY_FORMS,
            "action_head": ACTION_HEADS,
            "stop_mode": STOP_MODES,
            "sample_selection": SAMPLE_SELECTIONS,
            "scheduler": SCHEDULERS,
            "rgb_normalisation": RGB_NORMALISATIONS,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"config {name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.hidden_size % self.num_heads:
            raise ValueError(f"hidden_size {self.hidden_size} is not divisible by num_heads {self.num_heads}")
        for name in ("num_views", "horizon", "num_samples", "num_train_timesteps", "num_inference_steps",
                     "rgb_input_size", "depth_input_size", "max_instruction_tokens", "max_step_embedding"):
            if getattr(self, name) < 1:
                raise ValueError(f"config {name} must be >= 1, got {getattr(self, name)}")
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError(
                f"num_inference_steps {self.num_inference_steps} > num_train_timesteps {self.num_train_timesteps}"
            )
        if len(self.rgb_hw) != 2 or len(self.depth_hw) != 2:
            raise ValueError(f"rgb_hw and depth_hw must be (height, width), got {self.rgb_hw}, {self.depth_hw}")
        if any(d % self.unet_groups for d in self.down_dims):
            raise ValueError(f"every down_dims entry {self.down_dims} must be divisible by unet_groups {self.unet_groups}")
        if not (self.forward_step_m > 0 and 0 < self.turn_angle_deg < 180):
            raise ValueError(f"forward_step_m must be > 0 and turn_angle_deg in (0, 180), got "
                             f"{self.forward_step_m}, {self.turn_angle_deg}")
        if self.action_head == "discrete" and self.horizon != 1:
            raise ValueError(f"the discrete action head takes one action per decision; horizon must be 1, got {self.horizon}")
        if self.max_depth <= 0 or self.distance_norm_m <= 0:
            raise ValueError("max_depth and distance_norm_m must be > 0")
        if self.history_len < 0:
            raise ValueError(f"history_len must be >= 0, got {self.history_len}")
        if self.rgb_encoder == "clip" and not self.clip_weights:
            raise ValueError("rgb_encoder 'clip' needs clip_weights: a local open_clip weights file")
        if self.depth_encoder == "resnet50" and not self.depth_weights:
            raise ValueError("depth_encoder 'resnet50' needs depth_weights: a local ResNet-50 depth state dict")

    @property
    def effective_history_len(self) -> int:
        return 0 if self.history_form == "current_only" else self.history_len

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "DifNavConfig":
        """'cpu': small and fast enough for 2 CPU cores. 'paper': DifNav's sizes (hidden 768,
        2 panorama / 4 cross-modal / 9 language layers, U-Net down_dims 192-384-768, distance MLP
        768-192-48-1)."""
        if name == "cpu":
            base: dict[str, Any] = {}
        elif name == "paper":
            base = dict(
                hidden_size=768, num_heads=12, panorama_layers=2, cross_modal_layers=4,
                instruction_layers=9, down_dims=(192, 384, 768), diffusion_step_embed_dim=256,
                distance_mlp=(192, 48), regression_hidden=768, rgb_input_size=224,
            )
        else:
            raise ValueError(f"unknown preset {name!r}; known presets: 'cpu', 'paper'")
        base.update(overrides)
        return cls(**base)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        for key, value in out.items():
            if isinstance(value, tuple):
                out[key] = list(value)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "DifNavConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown DifNavConfig keys: {unknown}")
        return cls(**data)
