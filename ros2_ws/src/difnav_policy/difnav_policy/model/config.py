"""Configuration of the DifNav policy: one dataclass, two presets, dict round trip, and
load_config (a preset name or a JSON file)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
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
    """Everything that defines a DifNav policy; a checkpoint stores it (to_dict) and rebuilds the
    policy from it (from_dict). Lengths are metres, angles degrees, sizes pixels. It holds the
    paper's fields, the baselines' (the regression and discrete action heads, the stop modes of
    the stop ablation) and the levers the bundled checkpoints use, each marked "Not in the paper"
    (panorama_instruction_attention, episode_progress, stop_encoder, goal_auxiliary_weight,
    goal_mlp).

    Args:
        num_views: Views per panorama. The agent rejects a panorama with another count; the
            evaluation and DAgger runs ask the simulator for this many.
        rgb_hw: (height, width) of each RGB view the checkpoint expects; the agent resizes other
            resolutions to it, and evaluation renders at it.
        depth_hw: (height, width) of each depth view; the agent resizes other resolutions to it.
        max_depth: Depth range [m]: depth is divided by it and clipped to [0, 1] before the depth
            encoder, NaN/inf pixels become max_depth, and evaluation asks the simulator for it.
        rgb_encoder: Frozen RGB encoder: "efficientnet_lite0" (weights from its wheel, 1280-d) or
            "clip" (an open_clip image tower from clip_weights).
        rgb_input_size: Side [px] of the square image fed to EfficientNet-Lite0 (views are
            resized to it); the CLIP tower uses its own input size.
        rgb_normalisation: EfficientNet input scaling. "efficientnet_lite" is (x - 127) / 128, the
            TF reference's training scaling (it gives a more confident, same top-1 ImageNet class
            on a test photograph than mean/std), the default; "imagenet" is ImageNet mean/std.
        clip_model_name: open_clip model name, for rgb_encoder "clip".
        clip_weights: Local open_clip weights file, required by rgb_encoder "clip" (never
            downloaded).
        depth_encoder: "cnn": a small CNN trained with the policy; "resnet50": a frozen
            ResNet-50 loaded from depth_weights.
        depth_input_size: Side [px] of the square depth image (area resize) fed to the depth
            encoder.
        depth_cnn_channels: Output channels of the depth CNN's stride-2 conv stages; the last is
            its feature size (depth_encoder "cnn" only).
        depth_weights: Local ResNet-50 depth state dict, required by depth_encoder "resnet50".
        max_instruction_tokens: MiniLM-L6 tokens kept per instruction (longer ones are
            truncated); also the size of the instruction position embedding.
        instruction_layers: Trainable transformer layers over the frozen MiniLM token states
            (0: projection and embeddings only).
        hidden_size: Width D of every token and of the state S_t that the heads read.
        num_heads: Attention heads of every transformer layer; must divide hidden_size.
        panorama_layers: Transformer layers over the views of one panorama.
        cross_modal_layers: Layers of trajectory-to-instruction cross-attention followed by
            self-attention over [panorama; trajectory].
        panorama_instruction_attention: Not in the paper; the bundled checkpoint uses it: in
            every cross-modal layer the panorama's view tokens also cross-attend to the
            instruction (as the trajectory tokens do) before the self-attention, so each view can
            compare itself with the words (the views' features tell the objects apart; the
            paper's views meet the instruction only through the trajectory tokens). Default off:
            the paper's layers.
        dropout: Dropout probability in the transformer layers and on the panorama and
            instruction embeddings (training only).
        history_len: Past decision points in the trajectory tokens (paper: 3).
        history_form: Which past points: "latest" (the history_len most recent), "sparse" (every
            sparse_stride-th, newest first, at most history_len) or "current_only" (none; then
            history_len is ignored, see effective_history_len).
        sparse_stride: Stride, in decisions, of history_form "sparse" (paper: every fourth).
        max_step_embedding: Size of the embedding table of "decisions since this point"; larger
            counts share the last entry.
        episode_progress: Not in the paper; the bundled checkpoint uses it: add the episode's
            progress (decisions / 75, path length / 30 m so far) to the current trajectory token.
            The paper's state sees only the last history_len points, so its distance head must
            judge from the images alone how far along the instruction it is.
        action_head: "diffusion" (DifNav), "regression" (MLP to the waypoint, MSE) or "discrete"
            (the CMA-style STOP / FORWARD / TURN_LEFT / TURN_RIGHT classifier).
        horizon: Waypoints predicted per decision, each (dx forward, dy left) [m] in the agent
            frame; episode bags hold one, and the discrete head needs 1.
        waypoint_spacing: Waypoint distance [m]: the radius of the waypoint asked of the expert
            in evaluation and DAgger collection, and the initial action normalisation range
            (+-1.1 * waypoint_spacing per axis) until fit_action_stats sets it from the training
            actions.
        down_dims: Channel widths of the 1-D U-Net levels (diffusion head); each must be
            divisible by unet_groups.
        diffusion_step_embed_dim: Size of the sinusoidal diffusion-step embedding (even).
        unet_kernel_size: Kernel size of the U-Net's 1-D convolutions.
        unet_groups: GroupNorm groups in the U-Net.
        num_train_timesteps: Diffusion steps of the DDPM noise schedule (squared-cosine betas);
            training noise always follows DDPM.
        scheduler: Sampler at inference: "ddpm" or "ddim".
        num_inference_steps: Denoising steps per sample at inference (<= num_train_timesteps).
        num_samples: Waypoint samples per decision when DifNavPolicy.act is not told otherwise,
            and the navigator's when its num_samples parameter is 0 (its default).
        sample_selection: Which sample is executed: "medoid" (smallest summed distance to the
            others: one from the densest mode, never an average of modes), "first" or "random".
        regression_hidden: Hidden width of the regression head's MLP and of the discrete head's
            classifier.
        forward_step_m: Forward step [m] of the discrete head's FORWARD (VLN-CE: 0.25).
        turn_angle_deg: Turn [deg] of the discrete head's TURN_LEFT / TURN_RIGHT (VLN-CE: 15);
            the expert waypoint's label is a turn when it lies more than half of it off the heading.
        stop_mode: How the distance head decides to stop (the paper's stop ablation): "distance"
            (regress the normalised distance to the goal, MSE; stop below stop_threshold),
            "classification" (BCE on the expert's stop label; stop when p > stop_probability) or
            "weighted_classification" (the same with pos_weight stop_pos_weight). The discrete
            head stops by its own STOP action; the distance head then only reports.
        distance_norm_m: Distance normalisation [m]: the target is clip(geodesic distance /
            distance_norm_m, 0, 1), and predictions are reported as metres with it.
        stop_threshold: Stop when the predicted normalised distance is below it (stop_mode
            "distance"). 0.15 * 10 m = 1.5 m: half the 3 m success radius, so a prediction error
            up to 1.5 m still stops inside it.
        stop_probability: Stop when the predicted stop probability exceeds it (classification
            modes).
        stop_pos_weight: BCE weight of the rare positive (stop) label in
            "weighted_classification".
        distance_mlp: Hidden widths of the distance head's ReLU MLP from S_t to one logit.
        stop_encoder: Not in the paper; the bundled checkpoint uses it: the distance head reads
            its own state encoder (the same architecture as the action head's,
            model/state_encoder.py) instead of the action head's S_t. Why: a distance head
            re-fitted on the policy's own states with S_t fixed predicted 4-5 m whatever the true
            distance (the state, trained for the motion, does not carry the distance to the goal
            there). With its own encoder the stop can be trained on such states without moving
            the motion (the bundled checkpoint keeps its BC model's stop in a frozen one). A warm
            start that turns it on copies the state encoder's weights into it. Costs a second
            state-encoder pass per decision. Default False.
        distance_loss_weight: lambda in L = L_action + lambda * L_distance.
        goal_auxiliary_weight: Not in the paper; the bundled checkpoint uses 0.5: weight of an
            auxiliary training loss in which an MLP on S_t (model/goal_head.py) predicts the
            goal's bearing and distance in the agent frame. The goal is never an input, so the
            state can only meet it by grounding the instruction; every sample carries this
            target, while the waypoint loss needs the instruction only at first decisions and
            turns. 0 (default): no goal head, the paper's model. At inference the head only
            reports its distance (Decision.goal_distance_m, evaluation traces); the stop is the
            distance head's.
        goal_mlp: Hidden widths of the goal head's ReLU MLP from S_t to (cos, sin, distance).

    The experiment-only levers and the diagnosis controls (inputs a robot does not have, such
    as the episode's goal) are not here: they live in research/ (research.extension's
    ResearchConfig, a subclass), and a checkpoint that uses one loads only there
    (difnav_policy.legacy_config maps the keys older checkpoints store).
    """

    # Observation (what a checkpoint expects from the simulator or robot).
    num_views: int = 12
    rgb_hw: tuple[int, int] = (128, 128)
    depth_hw: tuple[int, int] = (128, 128)
    max_depth: float = 10.0

    # Frozen RGB encoder.
    rgb_encoder: str = "efficientnet_lite0"
    rgb_input_size: int = 128
    rgb_normalisation: str = "efficientnet_lite"
    clip_model_name: str = "ViT-B-32"
    clip_weights: str | None = None

    # Depth encoder.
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
    panorama_instruction_attention: bool = False
    dropout: float = 0.1
    history_len: int = 3
    history_form: str = "latest"
    sparse_stride: int = 4
    max_step_embedding: int = 100
    episode_progress: bool = False

    # Action head.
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
    forward_step_m: float = 0.25
    turn_angle_deg: float = 15.0

    # Distance / stop head.
    stop_mode: str = "distance"
    distance_norm_m: float = 10.0
    stop_threshold: float = 0.15
    stop_probability: float = 0.5
    stop_pos_weight: float = 10.0
    distance_mlp: tuple[int, ...] = (64, 16)
    distance_loss_weight: float = 1e-4
    stop_encoder: bool = False

    # Auxiliary goal head (not in the paper).
    goal_auxiliary_weight: float = 0.0
    goal_mlp: tuple[int, ...] = (64,)

    def __post_init__(self) -> None:
        self.rgb_hw = tuple(int(x) for x in self.rgb_hw)
        self.depth_hw = tuple(int(x) for x in self.depth_hw)
        self.depth_cnn_channels = tuple(int(x) for x in self.depth_cnn_channels)
        self.down_dims = tuple(int(x) for x in self.down_dims)
        self.distance_mlp = tuple(int(x) for x in self.distance_mlp)
        self.goal_mlp = tuple(int(x) for x in self.goal_mlp)
        self.validate()

    @classmethod
    def choices(cls) -> dict[str, tuple[str, ...]]:
        """The allowed values of every field that names a choice."""
        return {
            "rgb_encoder": RGB_ENCODERS,
            "depth_encoder": DEPTH_ENCODERS,
            "history_form": HISTORY_FORMS,
            "action_head": ACTION_HEADS,
            "stop_mode": STOP_MODES,
            "sample_selection": SAMPLE_SELECTIONS,
            "scheduler": SCHEDULERS,
            "rgb_normalisation": RGB_NORMALISATIONS,
        }

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> None:
        for name, allowed in self.choices().items():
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
        if not (self.goal_auxiliary_weight >= 0 and math.isfinite(self.goal_auxiliary_weight)):
            raise ValueError(f"goal_auxiliary_weight must be a finite number >= 0, got {self.goal_auxiliary_weight}")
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
        """The config of to_dict's output; unknown keys are an error. A stored config (a
        checkpoint's, a results file's, a JSON config file) may carry keys of older versions:
        read it with from_stored."""
        unknown = sorted(set(data) - set(cls.field_names()))
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys: {unknown}")
        return cls(**data)

    @classmethod
    def from_stored(cls, data: dict[str, Any]) -> "DifNavConfig":
        """The config of a stored dict of any version this project has written: the legacy
        keys are mapped first (legacy_config.upgrade_config: removed keys at their neutral
        value are dropped, a key whose value needs a lever outside this class is refused)."""
        from ..legacy_config import upgrade_config

        return cls.from_dict(upgrade_config(data, cls))


def load_config(spec: "str | os.PathLike | DifNavConfig", config_class: type = DifNavConfig) -> DifNavConfig:
    """A preset name ('cpu', 'paper'), a JSON file of config fields (read with from_stored), or a
    config, as a config_class (DifNavConfig or a subclass)."""
    if isinstance(spec, DifNavConfig):
        return spec
    if str(spec) in ("cpu", "paper"):
        return config_class.preset(str(spec))
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"--config {spec!r}: neither a preset ('cpu', 'paper') nor a JSON file")
    return config_class.from_stored(json.loads(path.read_text()))
