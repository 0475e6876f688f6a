"""Inference-only copy of the 1-D conditional U-Net (unet.ConditionalUnet1D) as dense matrix products.

Why: at DifNav's sizes (horizon 1, zero-padded to 4 positions; 8 samples per decision) every
Conv1d of the U-Net works on at most 4 temporal positions, so one decision (10 denoising steps) is
about 2000 tiny operator calls whose dispatch cost, not their 0.7 GFLOP, sets the latency; the
convolution kernels also compute the taps that only see zero padding. Here:

- a feature of C channels x L positions is one flat row (index c * L + l), and every convolution
  over its fixed length (the residual blocks' convolutions, their 1x1 residual convolutions, the
  stride-2 down and the transposed up convolutions) is a linear map of it: one addmm with a dense
  matrix read off the module's weights. The padding taps are simply absent, and the network input
  is read in its [horizon, action_dim] order with the padded positions dropped.
- A down or up convolution is followed by another linear map (the next block's convolution and
  residual convolution, or the final block's convolution): the two matrices are multiplied once
  here, so the resampling costs no operator of its own.
- GroupNorm runs on the flat rows directly: a group's channels are one contiguous run of the row,
  so group_norm over C * L "channels" is the same normalisation, with no reshapes. Its affine
  (per channel, repeated L times) is a separate addcmul: group_norm's own affine loops over the
  C * L one-position "channels" and costs twice the normalisation.
- The FiLM scale and bias of every residual block depend only on the diffusion step and on the
  condition S_t, which is fixed across the denoising steps of a decision: they are computed once per
  decision, for every step and every block, in one matrix product (condition()).
- The diffusion-step embeddings depend only on the sampler's timesteps: computed once per set of
  timesteps.

Outputs match ConditionalUnet1D up to float rounding (the summation order differs; the matrices
are built and multiplied in float64). The copy is a snapshot of the weights; is_stale() tells when
the module's parameters changed since.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .unet import ConditionalResidualBlock1D, ConditionalUnet1D


class _Affine:
    """x [M, n_in] -> x @ weight_t + bias, kept in float64 while the network is assembled."""

    def __init__(self, weight_t: torch.Tensor, bias: torch.Tensor, channels: int, length: int):
        self.weight_t, self.bias = weight_t, bias
        self.channels, self.length = channels, length  # of the output

    @classmethod
    def of_conv(cls, module: nn.Module, c_in: int, length_in: int) -> "_Affine":
        """A Conv1d / ConvTranspose1d on inputs of length_in positions, read off by applying it
        (without bias) to the unit basis in float64: every entry is one exact weight."""
        if getattr(module, "padding_mode", "zeros") != "zeros":
            raise ValueError(f"only zero-padded convolutions have a dense form, got {module}")
        n = c_in * length_in
        basis = torch.eye(n, dtype=torch.float64).view(n, c_in, length_in)
        w = module.weight.detach().double()
        if isinstance(module, nn.ConvTranspose1d):
            out = F.conv_transpose1d(basis, w, None, module.stride, module.padding, module.output_padding,
                                     module.groups, module.dilation)
        elif isinstance(module, nn.Conv1d):
            out = F.conv1d(basis, w, None, module.stride, module.padding, module.dilation, module.groups)
        else:
            raise TypeError(f"expected Conv1d or ConvTranspose1d, got {type(module).__name__}")
        c_out, length_out = out.shape[1:]
        bias = module.bias.detach().double().repeat_interleave(length_out)
        return cls(out.reshape(n, -1), bias, c_out, length_out)

    def after(self, first: "_Affine", rows: slice = slice(None)) -> "_Affine":
        """self applied to first's output: y = self(first(x)). With rows, first feeds only those
        input rows of self (a part of a concatenation); the other input rows are kept."""
        start, stop, _ = rows.indices(self.weight_t.shape[0])
        part = self.weight_t[start:stop]
        weight_t = torch.cat([self.weight_t[:start], first.weight_t @ part, self.weight_t[stop:]])
        return _Affine(weight_t, self.bias + first.bias @ part, self.channels, self.length)

    @classmethod
    def identity(cls, channels: int, length: int) -> "_Affine":
        n = channels * length
        return cls(torch.eye(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64), channels, length)

    def select_rows(self, rows: torch.Tensor) -> "_Affine":
        return _Affine(self.weight_t[rows], self.bias, self.channels, self.length)

    def linear(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.bias.float().contiguous(), self.weight_t.float().contiguous()


def _norm(norm: nn.GroupNorm, length: int) -> tuple[int, float, torch.Tensor, torch.Tensor]:
    """GroupNorm of c channels x L positions on the flat row: the affine repeated per position."""
    return (norm.num_groups, norm.eps, norm.weight.detach().float().repeat_interleave(length).contiguous(),
            norm.bias.detach().float().repeat_interleave(length).contiguous())


def _norm_mish(h: torch.Tensor, norm: tuple[int, float, torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """Mish(GroupNorm(h)) of a conv block, on flat rows."""
    groups, eps, weight, bias = norm
    return F.mish(torch.addcmul(bias, F.group_norm(h, groups, None, None, eps), weight), inplace=True)


class _ResidualBlock:
    """ConditionalResidualBlock1D with its FiLM (scale, bias) given, laid out flat."""

    def __init__(self, block: ConditionalResidualBlock1D, c_in: int, length: int):
        self.conv1 = _Affine.of_conv(block.blocks[0].block[0], c_in, length)
        self.conv2 = _Affine.of_conv(block.blocks[1].block[0], block.c_out, length)
        self.residual = None if isinstance(block.residual, nn.Identity) else _Affine.of_conv(block.residual, c_in, length)
        self.norm1 = _norm(block.blocks[0].block[1], length)
        self.norm2 = _norm(block.blocks[1].block[1], length)
        self.c_in, self.c_out, self.length = c_in, block.c_out, length
        self.film_size = 2 * block.c_out * length

    def _explicit_residual(self) -> _Affine:
        return self.residual if self.residual is not None else _Affine.identity(self.c_in, self.length)

    def read_input_through(self, first: _Affine, rows: slice = slice(None)) -> None:
        """The block's input (or its rows `rows`) is first's output: fold first into conv1 and
        the residual path (an identity residual becomes first itself)."""
        self.conv1, self.residual = self.conv1.after(first, rows), self._explicit_residual().after(first, rows)

    def select_input_rows(self, rows: torch.Tensor) -> None:
        """The block reads only these rows of its nominal input (the others are always zero)."""
        self.conv1, self.residual = self.conv1.select_rows(rows), self._explicit_residual().select_rows(rows)

    def finish(self) -> None:
        # conv1 and the residual convolution read the same input: one addmm for both, split after.
        first = self.conv1 if self.residual is None else _Affine(
            torch.cat([self.conv1.weight_t, self.residual.weight_t], dim=1),
            torch.cat([self.conv1.bias, self.residual.bias]), self.c_out, self.length)
        self.b1, self.w1 = first.linear()
        self.b2, self.w2 = self.conv2.linear()
        self.width = self.c_out * self.length

    def __call__(self, x: torch.Tensor, scale: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        h = torch.addmm(self.b1, x, self.w1)
        if self.residual is not None:
            h, x = h[:, : self.width], h[:, self.width:]
        h = torch.addcmul(bias, _norm_mish(h, self.norm1), scale)  # FiLM: scale * h + bias
        return _norm_mish(torch.addmm(self.b2, h, self.w2), self.norm2).add_(x)


class DenseConditionalUnet1D:
    """Inference copy of a ConditionalUnet1D for a fixed horizon. Usage per decision:
    film = net.condition(S_t [B, C], timesteps, num_samples); then per denoising step k:
    eps = net(x [B * num_samples, horizon, action_dim], k, film). Sample m of the batch belongs to
    condition m // num_samples (as cond.repeat_interleave(num_samples))."""

    def __init__(self, unet: ConditionalUnet1D, horizon: int):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        if unet.training:
            raise ValueError("the U-Net must be in eval mode")
        self.unet = unet
        self.horizon = horizon
        self.action_dim = d = int(unet.final_conv[1].out_channels)
        self._versions = self._parameter_versions()
        length = horizon + (-horizon) % unet.temporal_multiple
        film_layers: list[nn.Linear] = []

        def residual(block, c_in, length):
            film_layers.append(block.cond_encoder[1])
            return _ResidualBlock(block, c_in, length)

        self.down: list[tuple[_ResidualBlock, _ResidualBlock]] = []
        c_in, pending = d, None  # pending: a down convolution to fold into the next block
        for res1, res2, down in unet.down_modules:
            r1 = residual(res1, c_in, length)
            if pending is not None:
                r1.read_input_through(pending)
            r2 = residual(res2, r1.c_out, length)
            self.down.append((r1, r2))
            c_in = r2.c_out
            pending = None if isinstance(down, nn.Identity) else _Affine.of_conv(down, c_in, length)
            if pending is not None:
                length = pending.length
        if pending is not None:  # a last level that resamples (not in ConditionalUnet1D)
            raise ValueError("the deepest level must not down-sample")
        # The network input [M, horizon, D] flattened is index l * D + d; the padded [D, L] layout
        # that the convolutions see is d * L + l, and the padded positions are always zero.
        l0 = self.down[0][0].length
        rows = torch.tensor([c * l0 + t for t in range(horizon) for c in range(d)], dtype=torch.long)
        self.down[0][0].select_input_rows(rows)

        self.mid = []
        for res in unet.mid_modules:
            self.mid.append(residual(res, c_in, length))
            c_in = self.mid[-1].c_out
        self.up: list[tuple[_ResidualBlock, _ResidualBlock]] = []
        skips = [r2 for _, r2 in self.down]
        for res1, res2, up in unet.up_modules:
            skip = skips.pop()
            r1 = residual(res1, c_in + skip.c_out, length)
            if pending is not None:  # the previous level's up convolution feeds the x part of cat([x, skip])
                r1.read_input_through(pending, slice(0, pending.channels * pending.length))
            r2 = residual(res2, r1.c_out, length)
            self.up.append((r1, r2))
            pending = _Affine.of_conv(up, r2.c_out, length)
            c_in, length = pending.channels, pending.length
        final_conv = _Affine.of_conv(unet.final_conv[0].block[0], c_in, length)
        if pending is not None:
            final_conv = final_conv.after(pending)
        self.final_b1, self.final_w1 = final_conv.linear()
        self.final_norm = _norm(unet.final_conv[0].block[1], length)
        # The final 1x1 convolution only at the horizon's positions, written in [horizon, D] order.
        final = _Affine.of_conv(unet.final_conv[1], c_in, length)
        cols = torch.tensor([c * length + t for t in range(horizon) for c in range(d)], dtype=torch.long)
        self.final_b2, self.final_w2 = final.bias[cols].float().contiguous(), final.weight_t[:, cols].float().contiguous()

        self._blocks = [r for pair in self.down for r in pair] + self.mid + [r for pair in self.up for r in pair]
        for block in self._blocks:
            block.finish()
        # Every block's FiLM projection in one matrix [cond_dim, sum of 2 * c_out], and the index
        # that lays its output out flat per block: scale then bias, each channel repeated L times.
        self._film_weight_t = torch.cat([lin.weight.detach() for lin in film_layers], dim=0).t().contiguous()
        self._film_bias = torch.cat([lin.bias.detach() for lin in film_layers]).contiguous()
        index, offset = [], 0
        for block in self._blocks:
            channels = torch.arange(offset, offset + 2 * block.c_out)
            index.append(channels.repeat_interleave(block.length))
            offset += 2 * block.c_out
        self._film_index = torch.cat(index)
        self._film_sizes = [size for block in self._blocks for size in (block.film_size // 2,) * 2]
        self._step_embedding_cache: dict[tuple[int, ...], torch.Tensor] = {}

    @property
    def device(self) -> torch.device:
        return self._film_bias.device

    # ----- freshness -------------------------------------------------------------------------
    def _parameter_versions(self) -> tuple:
        return tuple((id(p), p.device, p._version) for p in self.unet.parameters())

    def is_stale(self) -> bool:
        """True when the U-Net's parameters were changed since this copy was made (in place, as by
        load_state_dict or an optimiser step; replaced; moved to another device): its matrices
        would then be out of date."""
        return self._parameter_versions() != self._versions

    # ----- per decision ------------------------------------------------------------------------
    @torch.no_grad()
    def step_embeddings(self, timesteps: torch.Tensor) -> torch.Tensor:
        """Diffusion-step embeddings [K, dsed] of the sampler's timesteps (cached: they depend on
        the timesteps and the weights only)."""
        key = tuple(int(t) for t in timesteps)
        emb = self._step_embedding_cache.get(key)
        if emb is None:
            emb = self.unet.diffusion_step_encoder(torch.as_tensor(key, device=self.device))
            self._step_embedding_cache[key] = emb
        return emb

    @torch.no_grad()
    def condition(self, global_cond: torch.Tensor, timesteps: torch.Tensor, num_samples: int) -> list[list]:
        """FiLM (scale, bias) of every residual block for every denoising step: film[k] holds
        scale, bias of block 0, then of block 1, ... at timesteps[k], each [B * num_samples, c_out * L]
        flat ([1, c_out * L], broadcast over the samples, when B is 1). cond_encoder is Mish then
        Linear on [step embedding; S_t], and S_t is the same at every step of the decision: one
        matrix product for all steps and blocks."""
        emb = self.step_embeddings(timesteps)
        k, b = emb.shape[0], global_cond.shape[0]
        cond = torch.cat([emb[:, None].expand(k, b, -1), global_cond[None].expand(k, -1, -1)], dim=-1)
        film = torch.addmm(self._film_bias, F.mish(cond.reshape(k * b, -1)), self._film_weight_t)
        flat = film[:, self._film_index].view(k, b, -1)
        if b > 1:  # sample m belongs to condition m // num_samples
            flat = flat.repeat_interleave(num_samples, dim=1)
        per_block = [part.unbind(0) for part in flat.split(self._film_sizes, dim=2)]
        return [[part[step] for part in per_block] for step in range(k)]

    def __call__(self, sample: torch.Tensor, step: int, film: list[list]) -> torch.Tensor:
        """Predicted noise [M, horizon, D] of sample [M, horizon, D] at denoising step index `step`
        (of the timesteps given to condition())."""
        m = sample.shape[0]
        params = iter(film[step])
        x = sample.reshape(m, -1)
        skips = []
        for r1, r2 in self.down:  # each level's down convolution is folded into the next level
            x = r2(r1(x, next(params), next(params)), next(params), next(params))
            skips.append(x)
        for res in self.mid:
            x = res(x, next(params), next(params))
        for r1, r2 in self.up:  # each level's up convolution is folded into what reads it
            x = torch.cat([x, skips.pop()], dim=1)
            x = r2(r1(x, next(params), next(params)), next(params), next(params))
        x = _norm_mish(torch.addmm(self.final_b1, x, self.final_w1), self.final_norm)
        return torch.addmm(self.final_b2, x, self.final_w2).view(m, self.horizon, self.action_dim)
