"""Cross-modal state encoder (paper Sec. State Encoding).

Per view: O = LN(W_V V_rgb) + LN(W_D V_depth) + LN(W_L [sin, cos heading]); a panorama
transformer gives O'. Instruction: frozen MiniLM token states, projected, plus position and token
type embeddings, through trainable transformer layers: W_hat.
Trajectory tokens T (newest first): the current point, then up to H past decision points, each
Avg(O') of the panorama seen there + LN(W_t [d/30, sin, cos, path/30, steps/10]) + u (embedding
of the number of decision steps since that point; 0 for the current point, whose geometry is
[0, 0, 1, 0, 0]). The current point is part of the trajectory as in the paper's T_t, so the
instruction reaches the state even without any history.
Cross-modal layers: T cross-attends to W_hat, then self-attention over [O'_t; T].
S_t = the output of the current point's trajectory token (after a final LayerNorm).
With config.episode_progress (not in the paper) the current token also gets
LN(W_p [decisions / 75, path / 30 m]) of the whole episode so far.

Extension points (a subclass, e.g. research/'s, overrides them; the paper's encoder has no
others): current_point_inputs (terms added to the current trajectory token) and
pooled_panoramas (how the current and past panoramas are encoded).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from ..history import HISTORY_GEOMETRY_DIM, PROGRESS_DIM, STEP_SCALE
from .config import DifNavConfig
from .encoders import MINILM_DIM, DepthCNN


def _encoder_layer(config: DifNavConfig) -> nn.TransformerEncoderLayer:
    d = config.hidden_size
    return nn.TransformerEncoderLayer(
        d, config.num_heads, 4 * d, config.dropout, activation="gelu", batch_first=True, norm_first=True
    )


def _encoder(config: DifNavConfig, layers: int) -> nn.Module:
    if layers == 0:
        return nn.Identity()
    return nn.TransformerEncoder(_encoder_layer(config), layers, enable_nested_tensor=False)


class LinearLN(nn.Module):
    def __init__(self, d_in: int, d_out: int):
        super().__init__()
        self.linear = nn.Linear(d_in, d_out)
        self.norm = nn.LayerNorm(d_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(self.linear(x))


class CrossModalLayer(nn.Module):
    """Trajectory tokens (and, with config.panorama_instruction_attention, the view tokens) attend
    to the instruction, then self-attention over [panorama; trajectory]."""

    def __init__(self, config: DifNavConfig):
        super().__init__()
        d = config.hidden_size
        self.norm_q = nn.LayerNorm(d)
        self.norm_kv = nn.LayerNorm(d)
        self.cross = nn.MultiheadAttention(d, config.num_heads, dropout=config.dropout, batch_first=True)
        self.drop = nn.Dropout(config.dropout)
        self.self_layer = _encoder_layer(config)
        self.pano_cross = None
        if config.panorama_instruction_attention:
            self.pano_norm_q = nn.LayerNorm(d)
            self.pano_cross = nn.MultiheadAttention(d, config.num_heads, dropout=config.dropout, batch_first=True)

    def forward(self, pano, traj, traj_pad, instr, instr_pad):
        kv = self.norm_kv(instr)
        attn, _ = self.cross(self.norm_q(traj), kv, kv, key_padding_mask=instr_pad, need_weights=False)
        traj = traj + self.drop(attn)
        if self.pano_cross is not None:
            attn, _ = self.pano_cross(self.pano_norm_q(pano), kv, kv, key_padding_mask=instr_pad, need_weights=False)
            pano = pano + self.drop(attn)
        x = torch.cat([pano, traj], dim=1)
        pad = torch.cat([torch.zeros_like(pano[..., 0], dtype=torch.bool), traj_pad], dim=1)
        x = self.self_layer(x, src_key_padding_mask=pad)
        return x[:, : pano.shape[1]], x[:, pano.shape[1]:]


@dataclass
class EncodedState:
    """What the state encoder computed for one batch: S_t, and the tokens it was read from
    (for heads that look at the views or the words themselves, e.g. the goal pointer)."""

    state: torch.Tensor  # [B, D] S_t
    panorama: torch.Tensor  # [B, V, D] the current panorama's view tokens after the cross-modal layers
    headings: torch.Tensor  # [B, V] their headings relative to the agent's +x [rad], left positive
    instruction: torch.Tensor  # [B, L, D] W_hat
    instruction_pad: torch.Tensor  # [B, L] True where a token is padding
    view_features: torch.Tensor | None = None  # [B, V, Drgb] the current panorama's frozen RGB features


class StateEncoder(nn.Module):
    def __init__(self, config: DifNavConfig, rgb_dim: int, depth_feature_dim: int | None = None):
        super().__init__()
        d = config.hidden_size
        self.config = config
        if config.depth_encoder == "cnn":
            self.depth_cnn = DepthCNN(config.depth_cnn_channels)
            depth_dim = self.depth_cnn.out_dim
        else:
            if depth_feature_dim is None:
                raise ValueError("a frozen depth encoder needs depth_feature_dim")
            self.depth_cnn = None
            depth_dim = depth_feature_dim
        self.rgb_proj = LinearLN(rgb_dim, d)
        self.depth_proj = LinearLN(depth_dim, d)
        self.angle_proj = LinearLN(2, d)
        self.pano_drop = nn.Dropout(config.dropout)
        self.panorama_encoder = _encoder(config, config.panorama_layers)

        self.word_proj = nn.Linear(MINILM_DIM, d)
        self.position_embedding = nn.Embedding(config.max_instruction_tokens, d)
        self.token_type_embedding = nn.Embedding(2, d)
        self.instr_norm = nn.LayerNorm(d)
        self.instr_drop = nn.Dropout(config.dropout)
        self.instruction_encoder = _encoder(config, config.instruction_layers)

        self.geometry_proj = LinearLN(HISTORY_GEOMETRY_DIM, d)
        self.step_embedding = nn.Embedding(config.max_step_embedding, d)
        self.modality_embedding = nn.Embedding(2, d)
        self.progress_proj = LinearLN(PROGRESS_DIM, d) if config.episode_progress else None
        self.cross_layers = nn.ModuleList(CrossModalLayer(config) for _ in range(config.cross_modal_layers))
        self.out_norm = nn.LayerNorm(d)

    def encode_panoramas(self, rgb: torch.Tensor, depth: torch.Tensor, headings: torch.Tensor) -> torch.Tensor:
        """rgb [N, V, Drgb], depth [N, V, 1, h, w] (cnn) or [N, V, Dd], headings [N, V] -> O' [N, V, D].
        Depth features [N, V, Dd] are taken as they are also with the CNN: a training with a
        frozen depth CNN encodes its cached views once (EpisodeFeatures.encode_depth)."""
        n, v = rgb.shape[:2]
        if self.depth_cnn is not None and depth.dim() == 5:
            depth_feat = self.depth_cnn(depth.reshape(n * v, *depth.shape[2:])).view(n, v, -1)
        else:
            depth_feat = depth
        angle = torch.stack([headings.sin(), headings.cos()], dim=-1)
        obs = self.rgb_proj(rgb) + self.depth_proj(depth_feat) + self.angle_proj(angle)
        return self.panorama_encoder(self.pano_drop(obs))

    def encode_instruction(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        length = tokens.shape[1]
        if length > self.config.max_instruction_tokens:
            raise ValueError(f"instruction has {length} tokens, max_instruction_tokens is "
                             f"{self.config.max_instruction_tokens}")
        if not bool(mask.any(dim=1).all()):
            raise ValueError("every instruction needs at least one valid token (instr_mask row all False)")
        pos = torch.arange(length, device=tokens.device)
        x = self.word_proj(tokens) + self.position_embedding(pos)[None] + self.token_type_embedding.weight[0]
        x = self.instr_drop(self.instr_norm(x))
        if isinstance(self.instruction_encoder, nn.Identity):
            return x
        return self.instruction_encoder(x, src_key_padding_mask=~mask)

    def _panoramas(self, rgb: torch.Tensor, depth: torch.Tensor, headings: torch.Tensor,
                   valid: torch.Tensor) -> torch.Tensor:
        """O' [B, slots, V, D] of the current and the valid past panoramas (zeros elsewhere): only
        those go through the panorama encoder. When every slot is valid (most training samples),
        the batch is encoded in place, without the gather and the scatter back."""
        b, slots, v = rgb.shape[:3]
        flat_rgb = rgb.reshape(b * slots, *rgb.shape[2:]).float()
        flat_depth = depth.reshape(b * slots, *depth.shape[2:]).float()
        heads = headings[:, None].expand(b, slots, -1).reshape(b * slots, -1)
        if bool(valid.all()):
            return self.encode_panoramas(flat_rgb, flat_depth, heads).view(b, slots, v, -1)
        idx = valid.flatten().nonzero().squeeze(-1)
        if idx.numel() == 0:  # no valid slot at all (only past slots can be given without the current)
            return flat_rgb.new_zeros(b, slots, v, self.config.hidden_size)
        enc = self.encode_panoramas(flat_rgb[idx], flat_depth[idx], heads[idx])
        return enc.new_zeros(b * slots, *enc.shape[1:]).index_copy(0, idx, enc).view(b, slots, *enc.shape[1:])

    def pooled_panoramas(self, rgb: torch.Tensor, depth: torch.Tensor, headings: torch.Tensor,
                         hist_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """O'_t [B, V, D] of the current panorama and Avg(O') [B, 1 + H, D] of the current and
        past ones (zeros for missing past points)."""
        valid = torch.cat([torch.ones_like(hist_mask[:, :1]), hist_mask], dim=1)
        pano_all = self._panoramas(rgb, depth, headings, valid)
        return pano_all[:, 0], pano_all.mean(dim=2)

    @staticmethod
    def current_input(batch: dict[str, torch.Tensor], key: str, b: int, dim: int, needed_by: str) -> torch.Tensor:
        """batch[key] as float [b, dim], or a ValueError saying that `needed_by` needs it."""
        value = batch.get(key)
        if value is None or value.shape != (b, dim):
            raise ValueError(f"{needed_by} needs {key} [{b}, {dim}], got "
                             f"{None if value is None else tuple(value.shape)}")
        return value.float()

    def current_point_inputs(self, batch: dict[str, torch.Tensor], b: int) -> list[torch.Tensor]:
        """Terms [B, D] added to the current trajectory token: the episode's progress
        (config.episode_progress), else none."""
        if self.progress_proj is None:
            return []
        return [self.progress_proj(self.current_input(batch, "progress", b, PROGRESS_DIM, "episode_progress"))]

    def forward(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """S_t [B, D] from the feature batch (see DifNavPolicy.compute_loss for the keys)."""
        return self.encode(batch).state

    def encode(self, batch: dict[str, torch.Tensor]) -> EncodedState:
        """S_t and the view and instruction tokens it came from."""
        rgb = batch["pano_rgb"]
        depth = batch["pano_depth"]
        b, slots = rgb.shape[:2]
        h = slots - 1
        hist_mask = batch["history_mask"].bool()
        if hist_mask.shape != (b, h):
            raise ValueError(f"history_mask must be [{b}, {h}] for pano slots {slots}, got {tuple(hist_mask.shape)}")
        geom = batch["history_geometry"].float()
        if geom.shape != (b, h, HISTORY_GEOMETRY_DIM):
            raise ValueError(f"history_geometry must be [{b}, {h}, {HISTORY_GEOMETRY_DIM}], got {tuple(geom.shape)}")
        headings = batch["headings"].float()
        if headings.shape != (b, rgb.shape[2]):
            raise ValueError(f"headings must be [{b}, {rgb.shape[2]}], got {tuple(headings.shape)}")

        valid = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=rgb.device), hist_mask], dim=1)
        pano_now, pooled = self.pooled_panoramas(rgb, depth, headings, hist_mask)

        current_geom = geom.new_tensor([0.0, 0.0, 1.0, 0.0, 0.0]).expand(b, 1, -1)
        all_geom = torch.cat([current_geom, geom], dim=1)
        steps = (all_geom[..., 4] * STEP_SCALE).round().long().clamp(0, self.config.max_step_embedding - 1)
        traj = pooled + self.geometry_proj(all_geom) + self.step_embedding(steps) + self.modality_embedding.weight[1]
        # Inputs of the current point only (the episode's progress).
        for term in self.current_point_inputs(batch, b):
            traj = torch.cat([traj[:, :1] + term[:, None], traj[:, 1:]], dim=1)
        pano = pano_now + self.modality_embedding.weight[0]
        traj_pad = ~valid

        instr = self.encode_instruction(batch["instr_tokens"].float(), batch["instr_mask"].bool())
        instr_pad = ~batch["instr_mask"].bool()
        for layer in self.cross_layers:
            pano, traj = layer(pano, traj, traj_pad, instr, instr_pad)
        return EncodedState(self.out_norm(traj[:, 0]), pano, headings, instr, instr_pad, rgb[:, 0])
