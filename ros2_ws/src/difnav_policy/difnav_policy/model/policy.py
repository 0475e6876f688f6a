"""DifNavPolicy: frozen encoders + state encoder + action head (diffusion; the regression and
discrete baselines) + distance head.

The trainable part works on frozen features, so a trainer can encode each panorama and each
instruction once (encode_panorama_frozen / encode_instruction_frozen) and cache the results.
Frozen encoders are built on first use and are not part of the module's state_dict: they are
rebuilt from their wheels (or configured local files).

A subclass extends the policy through its class attributes (config_class, state_encoder_class,
distance_head_class, output_class) and methods (build_goal_head, stop_decision,
set_stop_threshold); research/ does so for its experiment levers, and this module has no branch
for them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
import torch.nn as nn

from .config import DifNavConfig
from .diffusion_head import DiffusionHead, select_sample
from .discrete_head import STOP, DiscreteActionHead
from .distance_head import DistanceHead
from .encoders import (
    EfficientNetLite0Encoder,
    MiniLMInstructionEncoder,
    ResNet50DepthEncoder,
    build_rgb_encoder,
    preprocess_depth,
)
from ..history import GOAL_SCALE_M
from .goal_head import GoalHead
from .regression_head import RegressionHead
from .state_encoder import EncodedState, StateEncoder

# Frozen encoders are shared by every policy in the process with the same settings: they never
# change, and loading MiniLM takes seconds.
_FROZEN_CACHE: dict[tuple, nn.Module] = {}


@dataclass
class ActOutput:
    samples: torch.Tensor  # [B, N, horizon, 2] metres, agent frame (x forward, y left)
    chosen: torch.Tensor  # [B, horizon, 2] the executed sample (config.sample_selection)
    predicted_distance: torch.Tensor  # [B] metres (NaN for the classification stop modes)
    stop: torch.Tensor  # [B] bool
    stop_score: torch.Tensor  # [B] stop when stop_score < threshold (the distance head's score)
    threshold: float
    turn: torch.Tensor | None = None  # [B] heading change [rad] (discrete head; None: face the waypoint)
    goal_distance: torch.Tensor | None = None  # [B] the goal head's distance [m] (None without one)


class DifNavPolicy(nn.Module):
    config_class = DifNavConfig  # the config a checkpoint of this policy is read into
    state_encoder_class = StateEncoder
    distance_head_class = DistanceHead
    output_class = ActOutput

    def __init__(self, config: DifNavConfig):
        super().__init__()
        if type(config) is not self.config_class:  # a subclass's levers would be ignored silently
            raise TypeError(f"{type(self).__name__} needs a {self.config_class.__name__}, got {type(config).__name__}")
        config.validate()
        self.config = config
        self.__dict__["_frozen"] = {}
        if config.rgb_encoder == "efficientnet_lite0":
            rgb_dim = EfficientNetLite0Encoder.out_dim
        else:
            rgb_dim = self._frozen_encoder("rgb").out_dim
        depth_dim = None
        if config.depth_encoder == "resnet50":
            depth_dim = self._frozen_encoder("depth").out_dim
        self.state_encoder = self.state_encoder_class(config, rgb_dim, depth_dim)
        if config.action_head == "diffusion":
            self.action_head = DiffusionHead.from_config(config)
        elif config.action_head == "discrete":
            self.action_head = DiscreteActionHead(config.hidden_size, config.regression_hidden,
                                                  config.forward_step_m, config.turn_angle_deg)
        else:
            self.action_head = RegressionHead(config.hidden_size, config.horizon, 2, config.regression_hidden)
        self.distance_head = self.distance_head_class(config)
        # Not in the paper (config.stop_encoder): the distance head's own state encoder.
        self.stop_encoder = self.state_encoder_class(config, rgb_dim, depth_dim) if config.stop_encoder else None
        # Training-only auxiliary head; absent (and so not in the state_dict) at weight 0.
        self.goal_head = self.build_goal_head(config, rgb_dim)
        spacing = 1.1 * config.waypoint_spacing
        self.register_buffer("action_min", torch.full((config.horizon, 2), -spacing))
        self.register_buffer("action_max", torch.full((config.horizon, 2), spacing))

    def build_goal_head(self, config: DifNavConfig, rgb_dim: int) -> nn.Module | None:
        """The config's goal head: None at goal_auxiliary_weight 0 (the paper's model), else an
        MLP on S_t. rgb_dim: the frozen RGB features' width (for a subclass's heads)."""
        return GoalHead(config) if config.goal_auxiliary_weight > 0 else None

    # ----- frozen encoders -------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return self.action_min.device

    def _frozen_encoder(self, name: str) -> nn.Module:
        enc = self._frozen.get(name)
        if enc is None:
            c = self.config
            if name == "rgb":
                key = ("rgb", c.rgb_encoder, c.rgb_input_size, c.rgb_normalisation, c.clip_model_name, c.clip_weights)
                build = lambda: build_rgb_encoder(c)  # noqa: E731
            elif name == "depth":
                key = ("depth", c.depth_weights, c.depth_input_size)
                build = lambda: ResNet50DepthEncoder(c.depth_weights, c.depth_input_size)  # noqa: E731
            elif name == "text":
                key = ("text", c.max_instruction_tokens)
                build = lambda: MiniLMInstructionEncoder(c.max_instruction_tokens)  # noqa: E731
            else:
                raise KeyError(name)
            enc = _FROZEN_CACHE.get(key)
            if enc is None:
                enc = _FROZEN_CACHE[key] = build()
            self._frozen[name] = enc
        if "action_min" in self._buffers:
            enc.to(self.device)
        return enc

    def frozen_parameter_count(self) -> int:
        """Parameters of the frozen encoders built so far (not in state_dict, not trained)."""
        return sum(p.numel() for enc in self._frozen.values() for p in enc.parameters())

    @torch.inference_mode()
    def encode_panorama_frozen(self, rgb: torch.Tensor, depth: torch.Tensor) -> dict[str, torch.Tensor]:
        """rgb uint8 [B, V, H, W, 3], depth float metres [B, V, H, W] ->
        {'rgb': [B, V, Drgb], 'depth': [B, V, 1, s, s] in [0, 1] (depth CNN) or [B, V, Dd]}."""
        if rgb.dim() != 5 or rgb.shape[-1] != 3:
            raise ValueError(f"rgb must be [B, V, H, W, 3] uint8, got {tuple(rgb.shape)}")
        if depth.dim() != 4:
            raise ValueError(f"depth must be [B, V, H, W], got {tuple(depth.shape)}")
        if rgb.shape[:2] != depth.shape[:2]:
            raise ValueError(f"rgb {tuple(rgb.shape[:2])} and depth {tuple(depth.shape[:2])} differ in [B, V]")
        b, v = rgb.shape[:2]
        rgb_feat = self._frozen_encoder("rgb")(rgb.reshape(b * v, *rgb.shape[2:]).to(self.device))
        d = preprocess_depth(depth.reshape(b * v, *depth.shape[2:]).to(self.device),
                             self.config.depth_input_size, self.config.max_depth)
        if self.config.depth_encoder == "resnet50":
            d = self._frozen_encoder("depth")(d)
        return {"rgb": rgb_feat.view(b, v, -1).clone(), "depth": d.view(b, v, *d.shape[1:]).clone()}

    @torch.inference_mode()
    def encode_instruction_frozen(self, texts: list[str]) -> dict[str, torch.Tensor]:
        """{'tokens': [B, L, 384] float, 'mask': [B, L] bool}, L <= max_instruction_tokens."""
        tokens, mask = self._frozen_encoder("text")(list(texts) if not isinstance(texts, str) else texts)
        return {"tokens": tokens.clone(), "mask": mask.clone()}

    # ----- action normalisation ----------------------------------------------------------
    def set_action_stats(self, action_min, action_max) -> None:
        lo = torch.as_tensor(action_min, dtype=torch.float32, device=self.device)
        hi = torch.as_tensor(action_max, dtype=torch.float32, device=self.device)
        shape = (self.config.horizon, 2)
        if lo.shape != shape or hi.shape != shape:
            raise ValueError(f"action stats must be {list(shape)}, got {tuple(lo.shape)} and {tuple(hi.shape)}")
        if not bool(torch.isfinite(lo).all() and torch.isfinite(hi).all()) or bool((hi <= lo).any()):
            raise ValueError(f"action stats need finite min < max, got min {lo.tolist()} max {hi.tolist()}")
        self.action_min.copy_(lo)
        self.action_max.copy_(hi)

    def fit_action_stats(self, actions, margin: float = 1e-3) -> None:
        """Min-max stats from actions [N, horizon, 2] metres; a degenerate axis gets +-margin."""
        a = torch.as_tensor(actions, dtype=torch.float32)
        if a.dim() != 3 or a.shape[1:] != (self.config.horizon, 2) or a.shape[0] == 0:
            raise ValueError(f"actions must be [N>0, {self.config.horizon}, 2], got {tuple(a.shape)}")
        lo, hi = a.amin(dim=0), a.amax(dim=0)
        flat = (hi - lo) < 2 * margin
        lo = torch.where(flat, lo - margin, lo)
        hi = torch.where(flat, hi + margin, hi)
        self.set_action_stats(lo, hi)

    def normalise_action(self, action: torch.Tensor) -> torch.Tensor:
        return (2.0 * (action - self.action_min) / (self.action_max - self.action_min) - 1.0).clamp(-1.0, 1.0)

    def unnormalise_action(self, action_norm: torch.Tensor) -> torch.Tensor:
        return (action_norm + 1.0) * 0.5 * (self.action_max - self.action_min) + self.action_min

    # ----- training and acting -------------------------------------------------------------
    def _to_device(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: (v.to(self.device) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}

    def state(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """S_t [B, hidden_size]."""
        return self.state_encoder(self._to_device(batch))

    def stop_logit(self, batch: dict[str, torch.Tensor], s: torch.Tensor) -> torch.Tensor:
        """The distance head's logit [B] on S_t, or on the stop encoder's state when the config has one."""
        if self.stop_encoder is not None:
            s = self.stop_encoder(self._to_device(batch))
        return self.distance_head(s)

    def compute_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None,
                     distance: bool = True) -> dict[str, torch.Tensor]:
        """L = L_WP + lambda * L_dist (+ goal_auxiliary_weight * L_goal). Keys: pano_rgb,
        pano_depth [B, 1+H, V, ...], history_mask, history_geometry, headings, instr_tokens,
        instr_mask, action [B, horizon, 2] metres, distance [B] metres, stop [B] bool; goal
        [B, 3] with the goal head. distance=False leaves L_dist out (no "distance" key): for a
        training whose distance head and the encoder it reads are both fixed, where its forward
        pass would train nothing."""
        for key in ("action", "distance", "stop"):
            if key not in batch:
                raise ValueError(f"compute_loss batch lacks {key!r}")
        batch = self._to_device(batch)
        encoded = self.state_encoder.encode(batch)
        s = encoded.state
        action = batch["action"].float()
        if action.shape[1:] != (self.config.horizon, 2):
            raise ValueError(f"action must be [B, {self.config.horizon}, 2], got {tuple(action.shape)}")
        if isinstance(self.action_head, DiscreteActionHead):
            action_loss = self.action_head.loss(s, action, batch["stop"])
        else:
            action_loss = self.action_head.loss(s, self.normalise_action(action), generator=generator)
        loss = action_loss
        out = {"diffusion": action_loss.detach()}
        if distance:
            dist_loss = self.distance_head.loss(self.stop_logit(batch, s), batch["distance"], batch["stop"])
            loss = loss + self.config.distance_loss_weight * dist_loss
            out["distance"] = dist_loss.detach()
        if self.goal_head is not None:
            key = self.goal_head.target_key
            if key not in batch:
                raise ValueError(f"goal_auxiliary_weight > 0: the goal head needs the batch's {key!r} "
                                 f"(from {self.goal_head.target_source})")
            goal_loss = self.goal_head.loss(encoded, batch[key])
            loss = loss + self.config.goal_auxiliary_weight * goal_loss
            out["goal"] = goal_loss.detach()
        return {"loss": loss, **out}

    @torch.inference_mode()
    def act(self, batch: dict[str, torch.Tensor], num_samples: int | None = None,
            generator: torch.Generator | None = None) -> ActOutput:
        n = self.config.num_samples if num_samples is None else int(num_samples)
        was_training = self.training
        self.eval()
        try:
            encoded = self.state_encoder.encode(self._to_device(batch))
            s = encoded.state
            if isinstance(self.action_head, DiscreteActionHead):
                return self._act_discrete(batch, encoded, n)
            samples_norm = self.action_head.sample(s, n, generator=generator)
            samples = self.unnormalise_action(samples_norm)
            idx = select_sample(samples, self.config.sample_selection, generator=generator)
            chosen = samples[torch.arange(samples.shape[0], device=samples.device), idx]
            decision = self.stop_decision(batch, encoded)
        finally:
            self.train(was_training)
        return self.output_class(samples, chosen, **decision)

    def stop_decision(self, batch: dict[str, torch.Tensor], encoded: EncodedState) -> dict:
        """The stop fields of one decision's output_class: the distance head's metres
        (predicted_distance [B]), its stop score and stop [B] against its threshold, and the goal
        head's distance [B] (None without one)."""
        metres, score, stop = self.distance_head.decide(self.stop_logit(batch, encoded.state))
        return {"predicted_distance": metres, "stop_score": score, "stop": stop,
                "threshold": float(self.distance_head.threshold), "goal_distance": self.goal_distance(encoded)}

    def set_stop_threshold(self, threshold: float) -> None:
        """Replace the stop threshold (a normalised predicted distance, stop_mode "distance"; e.g.
        one chosen on a held-out part of train), in the config and the distance head."""
        if self.config.stop_mode != "distance" or not 0.0 < threshold < 1.0:
            raise ValueError(f"a stop threshold needs stop_mode 'distance' and a value in (0, 1), got "
                             f"{threshold} for stop_mode '{self.config.stop_mode}'")
        self.config = replace(self.config, stop_threshold=float(threshold))
        self.distance_head.threshold = float(threshold)

    def goal_distance(self, encoded: EncodedState) -> torch.Tensor | None:
        """The auxiliary goal head's straight-line distance [m], reported for stop diagnosis."""
        if self.goal_head is None:
            return None
        return self.goal_head(encoded)[:, 2].clamp(0.0, 1.0) * GOAL_SCALE_M

    def _act_discrete(self, batch: dict[str, torch.Tensor], encoded: EncodedState, n: int) -> ActOutput:
        """The classifier's action; STOP ends the episode (as CMA), the distance head only
        reports. The one action fills every sample slot."""
        s = encoded.state
        actions, offset, turn, margin = self.action_head.act(s)
        chosen = offset[:, None]
        metres, _, _ = self.distance_head.decide(self.stop_logit(batch, s))
        return self.output_class(chosen[:, None].expand(-1, n, -1, -1).contiguous(), chosen, metres,
                                 actions == STOP, margin, 0.0, turn, self.goal_distance(encoded))

    def train(self, mode: bool = True) -> "DifNavPolicy":
        if mode and isinstance(self.action_head, DiffusionHead):
            self.action_head.set_fast_network(None)
        return super().train(mode)

    def optimize_for_inference(self, example_batch_size: int = 8, reference: bool = False) -> None:
        """Inference copies for speed on CPU. The diffusion head samples through a dense copy of
        the U-Net and a precomputed DDPM/DDIM step plan (fast_unet.py, sampler.py: the same
        samples up to float rounding; undone by train()); EfficientNet runs fused oneDNN
        convolutions (fast_efficientnet.py: bit-identical to the traced graph; the encoder is
        frozen, so for good). reference=True: the previous optimisation instead (a traced, frozen
        U-Net in diffusers' scheduler loop, about 2x faster than eager; the traced EfficientNet
        graph), which bench_latency reports as "before"."""
        self.eval()
        rgb = self._frozen_encoder("rgb")
        if isinstance(rgb, EfficientNetLite0Encoder):
            rgb.enable_jit(True, reference=reference)
        if not isinstance(self.action_head, DiffusionHead):
            return
        if not reference:
            self.action_head.set_fast_network(self.action_head.build_fast_network())
            return
        net = self.action_head.noise_pred_net
        x = torch.zeros(example_batch_size, self.config.horizon, 2, device=self.device)
        t = torch.zeros(example_batch_size, dtype=torch.long, device=self.device)
        c = torch.zeros(example_batch_size, self.config.hidden_size, device=self.device)
        with torch.no_grad():
            traced = torch.jit.freeze(torch.jit.trace(net, (x, t, c), check_trace=False))
        self.action_head.set_fast_network(traced)
