"""Conditional diffusion policy head: noise-prediction loss and the sampler (DDPM or DDIM).

The network (ConditionalUnet1D) is separate from the scheduler. Actions are in the normalised
space [-1, 1] (clip_sample keeps samples there); un-normalising is the policy's job.

Sampling has two paths with the same draws from the generator. The reference: the U-Net module
and diffusers' scheduler, the definition. The fast one (set_fast_network with a
DenseConditionalUnet1D, see DifNavPolicy.optimize_for_inference): the dense U-Net copy and a
precomputed step plan (sampler.py), all samples of a decision in one batch per step; the same
samples up to float rounding (the same draws from the generator), several times faster on CPU.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler

from .config import SAMPLE_SELECTIONS, DifNavConfig
from .fast_unet import DenseConditionalUnet1D
from .sampler import make_step_plan, sample_actions
from .unet import ConditionalUnet1D


def make_scheduler(kind: str, num_train_timesteps: int):
    """DifNav's scheduler: 10 train steps, squared-cosine betas, clipped samples, epsilon target."""
    kwargs = dict(
        num_train_timesteps=num_train_timesteps,
        beta_schedule="squaredcos_cap_v2",
        clip_sample=True,
        prediction_type="epsilon",
    )
    if kind == "ddpm":
        return DDPMScheduler(**kwargs)
    if kind == "ddim":
        return DDIMScheduler(**kwargs)
    raise ValueError(f"scheduler must be 'ddpm' or 'ddim', got {kind!r}")


class DiffusionHead(nn.Module):
    def __init__(
        self,
        cond_dim: int,
        horizon: int = 1,
        action_dim: int = 2,
        down_dims: tuple[int, ...] = (64, 128, 256),
        diffusion_step_embed_dim: int = 128,
        kernel_size: int = 3,
        groups: int = 8,
        num_train_timesteps: int = 10,
        scheduler: str = "ddpm",
        num_inference_steps: int = 10,
    ):
        super().__init__()
        self.horizon = horizon
        self.action_dim = action_dim
        self.noise_pred_net = ConditionalUnet1D(
            action_dim, cond_dim, down_dims, diffusion_step_embed_dim, kernel_size, groups
        )
        # Training noise always follows DDPM's forward process; the sampler may be DDIM.
        self.train_scheduler = make_scheduler("ddpm", num_train_timesteps)
        self.sampler = make_scheduler(scheduler, num_train_timesteps)
        self.num_train_timesteps = num_train_timesteps
        self.num_inference_steps = num_inference_steps
        self.__dict__["_fast_net"] = None
        self.__dict__["_step_plan"] = None

    @classmethod
    def from_config(cls, config: DifNavConfig) -> "DiffusionHead":
        return cls(
            cond_dim=config.hidden_size,
            horizon=config.horizon,
            down_dims=config.down_dims,
            diffusion_step_embed_dim=config.diffusion_step_embed_dim,
            kernel_size=config.unet_kernel_size,
            groups=config.unet_groups,
            num_train_timesteps=config.num_train_timesteps,
            scheduler=config.scheduler,
            num_inference_steps=config.num_inference_steps,
        )

    def loss(self, cond: torch.Tensor, action_norm: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE between the added and the predicted noise at a random diffusion step."""
        if action_norm.shape[1:] != (self.horizon, self.action_dim):
            raise ValueError(
                f"action_norm must be [B, {self.horizon}, {self.action_dim}], got {tuple(action_norm.shape)}"
            )
        b = action_norm.shape[0]
        noise = torch.randn(action_norm.shape, generator=generator, device=action_norm.device)
        steps = torch.randint(0, self.num_train_timesteps, (b,), generator=generator, device=action_norm.device)
        noisy = self.train_scheduler.add_noise(action_norm, noise, steps)
        pred = self.noise_pred_net(noisy, steps, cond)
        return F.mse_loss(pred, noise)

    def set_fast_network(self, net) -> None:
        """An inference copy of noise_pred_net (None: use the module). A DenseConditionalUnet1D
        samples through the step plan; any other module (e.g. a traced U-Net) replaces the module
        in the scheduler loop. Kept out of the module tree so it never enters state_dict or the
        optimiser."""
        self.__dict__["_fast_net"] = net
        self.__dict__["_step_plan"] = None

    def build_fast_network(self) -> DenseConditionalUnet1D:
        return DenseConditionalUnet1D(self.noise_pred_net, self.horizon)

    def _plan(self):
        """The step plan of the sampler (None when the scheduler has options it lacks)."""
        key = self.num_inference_steps
        cached = self._step_plan
        if cached is None or cached[0] != key:
            try:
                plan = make_step_plan(self.sampler, self.num_inference_steps)
            except NotImplementedError:
                plan = None
            cached = (key, plan)
            self.__dict__["_step_plan"] = cached
        return cached[1]

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, num_samples: int, generator: torch.Generator | None = None,
               reference: bool = False) -> torch.Tensor:
        """num_samples action sequences per condition in one batch: [B, N, horizon, action_dim].
        reference: the U-Net module and diffusers' scheduler, whatever fast network is set."""
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        fast = None if (reference or self.training) else self._fast_net
        if isinstance(fast, DenseConditionalUnet1D):
            if fast.is_stale():  # the weights changed (load_state_dict, .to(device)): copy them again
                fast = self.build_fast_network()
                self.set_fast_network(fast)
            plan = self._plan()
            if plan is not None:
                return sample_actions(fast, plan, cond, num_samples, self.horizon, self.action_dim, generator)
            fast = None
        b = cond.shape[0]
        cond_rep = cond.repeat_interleave(num_samples, dim=0)
        x = torch.randn((b * num_samples, self.horizon, self.action_dim), generator=generator, device=cond.device)
        self.sampler.set_timesteps(self.num_inference_steps, device=cond.device)
        x = x * self.sampler.init_noise_sigma
        net = self.noise_pred_net if fast is None else fast
        for t in self.sampler.timesteps:
            steps = t.expand(x.shape[0]).to(cond.device)
            eps = net(x, steps, cond_rep)
            x = self.sampler.step(eps, t, x, generator=generator).prev_sample
        return x.view(b, num_samples, self.horizon, self.action_dim)


def select_sample(samples: torch.Tensor, rule: str, generator: torch.Generator | None = None) -> torch.Tensor:
    """Index [B] of the executed sample among [B, N, horizon, 2].

    medoid: the sample with the smallest summed distance to the others, i.e. one from the
    densest mode (never an average between modes). first: index 0. random: uniform.
    """
    b, n = samples.shape[:2]
    if rule == "first" or n == 1:
        return torch.zeros(b, dtype=torch.long, device=samples.device)
    if rule == "random":
        return torch.randint(0, n, (b,), generator=generator, device=samples.device)
    if rule == "medoid":
        flat = samples.reshape(b, n, -1)
        return torch.cdist(flat, flat).sum(dim=-1).argmin(dim=-1)
    raise ValueError(f"sample_selection must be one of {SAMPLE_SELECTIONS}, got {rule!r}")
