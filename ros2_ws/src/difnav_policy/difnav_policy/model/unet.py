"""1-D conditional U-Net noise predictor (after diffusion_policy's ConditionalUnet1D).

Residual blocks of Conv1d - GroupNorm - Mish, FiLM-conditioned (per-channel scale and bias) on
[sinusoidal diffusion-step embedding; global condition S_t]. Each level but the last halves the
temporal axis. DifNav predicts a horizon of 1, which a stride-2 path cannot halve and double back;
the input is therefore zero-padded on the temporal axis to a multiple of 2**(levels-1) and the
output cropped back to the horizon (the padded positions carry no target and are discarded).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        if dim % 2:
            raise ValueError(f"sinusoidal embedding dim must be even, got {dim}")
        half = dim // 2
        freqs = torch.exp(torch.arange(half, dtype=torch.float32) * -(math.log(10000.0) / max(half - 1, 1)))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.float()[:, None] * self.freqs[None]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class Conv1dBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, kernel_size: int, groups: int):
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(groups, c_out),
            nn.Mish(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class ConditionalResidualBlock1D(nn.Module):
    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, groups: int):
        super().__init__()
        self.blocks = nn.ModuleList([
            Conv1dBlock(c_in, c_out, kernel_size, groups),
            Conv1dBlock(c_out, c_out, kernel_size, groups),
        ])
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        out = self.blocks[0](x)
        scale, bias = self.cond_encoder(cond).unsqueeze(-1).chunk(2, dim=1)
        out = self.blocks[1](scale * out + bias)
        return out + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """eps = f(noisy actions [B, T, input_dim], diffusion step [B], global cond [B, C])."""

    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        down_dims: tuple[int, ...] = (64, 128, 256),
        diffusion_step_embed_dim: int = 128,
        kernel_size: int = 3,
        groups: int = 8,
    ):
        super().__init__()
        if not down_dims:
            raise ValueError("down_dims must not be empty")
        dsed = diffusion_step_embed_dim
        self.diffusion_step_encoder = nn.Sequential(
            SinusoidalPosEmb(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(), nn.Linear(4 * dsed, dsed)
        )
        cond_dim = dsed + global_cond_dim
        dims = (input_dim, *down_dims)
        pairs = list(zip(dims[:-1], dims[1:]))
        self.down_modules = nn.ModuleList()
        for i, (c_in, c_out) in enumerate(pairs):
            last = i == len(pairs) - 1
            self.down_modules.append(nn.ModuleList([
                ConditionalResidualBlock1D(c_in, c_out, cond_dim, kernel_size, groups),
                ConditionalResidualBlock1D(c_out, c_out, cond_dim, kernel_size, groups),
                nn.Conv1d(c_out, c_out, 3, stride=2, padding=1) if not last else nn.Identity(),
            ]))
        mid = down_dims[-1]
        self.mid_modules = nn.ModuleList([
            ConditionalResidualBlock1D(mid, mid, cond_dim, kernel_size, groups),
            ConditionalResidualBlock1D(mid, mid, cond_dim, kernel_size, groups),
        ])
        self.up_modules = nn.ModuleList()
        # Every up level doubles the length: the deepest skip is consumed first and the
        # shallowest (full length) one is left unused, as in diffusion_policy.
        for c_in, c_out in reversed(pairs[1:]):
            self.up_modules.append(nn.ModuleList([
                ConditionalResidualBlock1D(2 * c_out, c_in, cond_dim, kernel_size, groups),
                ConditionalResidualBlock1D(c_in, c_in, cond_dim, kernel_size, groups),
                nn.ConvTranspose1d(c_in, c_in, 4, stride=2, padding=1),
            ]))
        start = down_dims[0]
        self.final_conv = nn.Sequential(Conv1dBlock(start, start, kernel_size, groups), nn.Conv1d(start, input_dim, 1))
        self.temporal_multiple = 2 ** (len(down_dims) - 1)

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        if sample.dim() != 3:
            raise ValueError(f"sample must be [B, T, D], got {tuple(sample.shape)}")
        horizon = sample.shape[1]
        x = sample.transpose(1, 2)
        pad = (-horizon) % self.temporal_multiple
        if pad:
            x = F.pad(x, (0, pad))
        if timestep.dim() == 0:
            timestep = timestep.expand(sample.shape[0])
        cond = torch.cat([self.diffusion_step_encoder(timestep.to(sample.device)), global_cond], dim=-1)
        skips = []
        for res1, res2, down in self.down_modules:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = down(x)
        for res in self.mid_modules:
            x = res(x, cond)
        for res1, res2, up in self.up_modules:
            x = torch.cat([x, skips.pop()], dim=1)
            x = up(res2(res1(x, cond), cond))
        x = self.final_conv(x)
        return x[..., :horizon].transpose(1, 2)
