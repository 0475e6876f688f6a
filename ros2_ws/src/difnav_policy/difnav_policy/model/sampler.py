"""The fast sampler: the denoising loop with a precomputed step plan and the dense U-Net copy.

diffusers' DDPMScheduler.step / DDIMScheduler.step look the step's coefficients up and recompute
them at every call (index search over the timesteps, a dozen scalar tensor operations); at 10 steps
of 8 tiny samples that bookkeeping costs about as much as the arithmetic. A step plan computes each
step's coefficients once, with the scheduler's own expressions in the same order and precision,
and then applies the same tensor operations as step(): for the same model output and generator it
gives bit-identical samples (test_fast_inference checks it against the scheduler). Schedulers with
options that the plan does not implement raise NotImplementedError; the caller keeps the scheduler.

sample_actions runs the loop: the FiLM conditions of all steps once (the condition S_t is fixed
during a decision), then per step one batched call of the dense U-Net for all samples and the
planned step, on one intra-op thread (see SAMPLER_THREADS).
"""

from __future__ import annotations

import contextlib
import copy

import torch
from diffusers import DDIMScheduler, DDPMScheduler


def _check_common(scheduler) -> None:
    cfg = scheduler.config
    if cfg.prediction_type != "epsilon" or cfg.thresholding:
        raise NotImplementedError(f"step plan needs prediction_type 'epsilon' without thresholding, got "
                                  f"{cfg.prediction_type!r}, thresholding={cfg.thresholding}")


class _StepPlan:
    """What both plans read from the scheduler: its inference timesteps, initial noise scale and
    x_0 clipping; the subclass fills self.steps, one coefficient tuple per timestep."""

    def __init__(self, scheduler, num_inference_steps: int):
        _check_common(scheduler)
        s = copy.deepcopy(scheduler)  # set_timesteps changes the scheduler's state
        s.set_timesteps(num_inference_steps)
        self.timesteps = s.timesteps.clone()
        self.init_noise_sigma = float(s.init_noise_sigma)
        self.clip = float(s.config.clip_sample_range) if s.config.clip_sample else None
        self.steps = []
        self._scheduler = s

    def __len__(self) -> int:
        return len(self.steps)


class DDPMStepPlan(_StepPlan):
    """DDPMScheduler.step (epsilon prediction, fixed_small variance, optional clipping of the
    predicted x_0) for each of the scheduler's inference timesteps."""

    def __init__(self, scheduler: DDPMScheduler, num_inference_steps: int):
        if scheduler.config.variance_type != "fixed_small":
            raise NotImplementedError(f"step plan needs variance_type 'fixed_small', got {scheduler.config.variance_type!r}")
        super().__init__(scheduler, num_inference_steps)
        s = self._scheduler
        # The expressions of DDPMScheduler.step, on the same 0-d float32 tensors.
        for t in s.timesteps:
            prev_t = s.previous_timestep(t)
            alpha_prod_t = s.alphas_cumprod[t]
            alpha_prod_t_prev = s.alphas_cumprod[prev_t] if prev_t >= 0 else s.one
            beta_prod_t = 1 - alpha_prod_t
            beta_prod_t_prev = 1 - alpha_prod_t_prev
            current_alpha_t = alpha_prod_t / alpha_prod_t_prev
            current_beta_t = 1 - current_alpha_t
            x0_coeff = (alpha_prod_t_prev ** (0.5) * current_beta_t) / beta_prod_t
            xt_coeff = current_alpha_t ** (0.5) * beta_prod_t_prev / beta_prod_t
            std = s._get_variance(t) ** 0.5 if t > 0 else None
            self.steps.append((beta_prod_t ** (0.5), alpha_prod_t ** (0.5), x0_coeff, xt_coeff, std))

    def step(self, k: int, eps: torch.Tensor, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """x_{t-1} from x_t and the predicted noise at the k-th timestep: DDPMScheduler.step's
        prev_sample, drawing its variance noise from generator exactly as it does."""
        sqrt_beta_prod, sqrt_alpha_prod, x0_coeff, xt_coeff, std = self.steps[k]
        x0 = (x - sqrt_beta_prod * eps) / sqrt_alpha_prod  # predicted x_0, formula (15) of DDPM
        if self.clip is not None:
            x0 = x0.clamp_(-self.clip, self.clip)
        prev = x0_coeff * x0 + xt_coeff * x  # posterior mean, formula (7)
        if std is not None:
            prev = prev + std * _randn_like_diffusers(eps, generator)
        return prev


class DDIMStepPlan(_StepPlan):
    """DDIMScheduler.step with eta 0 (deterministic, as DiffusionHead calls it)."""

    def __init__(self, scheduler: DDIMScheduler, num_inference_steps: int):
        super().__init__(scheduler, num_inference_steps)
        s = self._scheduler
        for t in s.timesteps:
            prev_t = t - s.config.num_train_timesteps // s.num_inference_steps
            alpha_prod_t = s.alphas_cumprod[t]
            alpha_prod_t_prev = s.alphas_cumprod[prev_t] if prev_t >= 0 else s.final_alpha_cumprod
            beta_prod_t = 1 - alpha_prod_t
            std_dev_t = 0.0 * s._get_variance(t, prev_t) ** (0.5)
            direction = (1 - alpha_prod_t_prev - std_dev_t**2) ** (0.5)
            self.steps.append((beta_prod_t ** (0.5), alpha_prod_t ** (0.5), alpha_prod_t_prev ** (0.5), direction))

    def step(self, k: int, eps: torch.Tensor, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        sqrt_beta_prod, sqrt_alpha_prod, sqrt_alpha_prod_prev, direction = self.steps[k]
        x0 = (x - sqrt_beta_prod * eps) / sqrt_alpha_prod
        if self.clip is not None:
            x0 = x0.clamp_(-self.clip, self.clip)
        return sqrt_alpha_prod_prev * x0 + direction * eps


def _randn_like_diffusers(like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """diffusers.utils.torch_utils.randn_tensor for one generator: drawn on the generator's device
    (a CPU generator draws on the CPU) and moved to like's device."""
    device = like.device if generator is None else generator.device
    return torch.randn(like.shape, generator=generator, device=device, dtype=like.dtype).to(like.device)


def make_step_plan(scheduler, num_inference_steps: int):
    """The step plan of a scheduler; its coefficients are 0-d CPU tensors, as diffusers' are
    (a 0-d CPU tensor multiplies a tensor on any device as a scalar)."""
    if isinstance(scheduler, DDPMScheduler):
        return DDPMStepPlan(scheduler, num_inference_steps)
    if isinstance(scheduler, DDIMScheduler):
        return DDIMStepPlan(scheduler, num_inference_steps)
    raise NotImplementedError(f"no step plan for {type(scheduler).__name__}")


@contextlib.contextmanager
def intra_op_threads(n: int | None):
    """torch's intra-op thread count set to n for the block (None: unchanged). Setting it costs
    well under a microsecond."""
    previous = torch.get_num_threads()
    if n is None or n == previous:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


# The sampler's operators work on [8, <= 512] rows: far below the size where splitting one over
# threads pays, and every split operator (addmm, group_norm) is a synchronisation point that costs
# more than its work; on a loaded machine it waits for a descheduled thread (on the 2-core machine
# with other jobs running, 2 threads made sampling over 10x slower than 1).
SAMPLER_THREADS = 1


@torch.no_grad()
def sample_actions(network, plan, cond: torch.Tensor, num_samples: int, horizon: int, action_dim: int,
                   generator: torch.Generator | None = None, threads: int | None = SAMPLER_THREADS) -> torch.Tensor:
    """num_samples action sequences per condition S_t [B, C], all in one batch per denoising step:
    [B, N, horizon, action_dim]. network is a DenseConditionalUnet1D. Draws from generator in the
    order of DiffusionHead's reference loop (the initial noise, then each step's variance noise).
    threads: intra-op threads while sampling (None: leave torch's setting)."""
    with intra_op_threads(threads if cond.device.type == "cpu" else None):
        return _denoise(network, plan, cond, num_samples, horizon, action_dim, generator)


def _denoise(network, plan, cond, num_samples, horizon, action_dim, generator):
    b = cond.shape[0]
    x = torch.randn((b * num_samples, horizon, action_dim), generator=generator, device=cond.device)
    if plan.init_noise_sigma != 1.0:
        x = x * plan.init_noise_sigma
    film = network.condition(cond, plan.timesteps, num_samples)
    for k in range(len(plan)):
        x = plan.step(k, network(x, k, film), x, generator)
    return x.view(b, num_samples, horizon, action_dim)
