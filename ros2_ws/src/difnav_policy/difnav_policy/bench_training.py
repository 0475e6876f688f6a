"""Training throughput with cached features: samples per second of one optimiser step.

python -m difnav_policy.bench_training [--config PATH|CKPT.pt|cpu|paper] [--batch-size 64] [--threads 2]
    [--repeats 10] [--reference] [--no-breakdown] [--clock wall|cpu]
    [--freeze-depth-cnn] [--train-only MODULE...]

A step is what `train` does per batch once the frozen features are cached: the state encoder
(with the trainable depth CNN) over the current and 3 past panoramas, the diffusion and distance
losses, backward, AdamW and the EMA update. The batch is random features of the config's shapes
(throughput does not depend on their values; every past slot is valid, the most expensive
case). Not timed: gathering the batch from the feature tables, the learning-rate schedule, logging.

--freeze-depth-cnn and --train-only time the step of the DAgger recipes (`train` with the same
options): the depth views come as the frozen CNN's features, the modules left out stay fixed (in
eval mode), and L_dist leaves the step when it would train nothing (`trains_distance`). A
checkpoint as --config gives its config (e.g. R1's stop encoder); its weights do not change the
time, so the policy is built from random weights either way.

--reference also times the implementation before the training-speed work (the per-parameter
AdamW and EMA loops, the panorama gather even when every slot is valid, glibc's default heap
trimming) in a fresh child process, since the heap setting is process-wide, and prints the
ratio. The breakdown times each component's forward+backward alone on the inputs it sees in a
step (the rest: projections, embeddings, losses, the autograd engine's glue).

On a machine whose cores are busy with other work, several threads spin and crawl: compare
--threads 1 too, and --clock cpu (process CPU time) gives steadier numbers than wall time there.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Callable

import torch

from .checkpoint import read_checkpoint_config
from .history import GOAL_DIM, HISTORY_GEOMETRY_DIM, PROGRESS_DIM
from .model.config import load_config
from .model.encoders import MINILM_DIM
from .model.policy import DifNavPolicy
from .model.state_encoder import StateEncoder
from .resources import package_share_file
from .training.train import (EMA_POWER, freeze_all_but, frozen_depth_cnn, keep_freed_memory, make_optimizer,
                             trains_distance)

INSTRUCTION_TOKENS = 40  # typical procedural instruction length in MiniLM tokens


def random_batch(policy: DifNavPolicy, batch_size: int, generator: torch.Generator,
                 depth_features: bool = False) -> dict[str, torch.Tensor]:
    """depth_features: the depth views as the depth CNN's features (a frozen CNN's cached
    encoding), not as images."""
    cfg = policy.config
    slots, views = 1 + cfg.effective_history_len, cfg.num_views
    rgb_dim = policy.state_encoder.rgb_proj.linear.in_features
    size = cfg.depth_input_size
    rand = lambda *shape: torch.rand(*shape, generator=generator)  # noqa: E731
    depth_shape = (policy.state_encoder.depth_cnn.out_dim,) if depth_features else (1, size, size)
    return {
        "pano_rgb": rand(batch_size, slots, views, rgb_dim),
        "pano_depth": rand(batch_size, slots, views, *depth_shape),
        "history_mask": torch.ones(batch_size, slots - 1, dtype=torch.bool),
        "history_geometry": rand(batch_size, slots - 1, HISTORY_GEOMETRY_DIM),
        "progress": rand(batch_size, PROGRESS_DIM), "goal": rand(batch_size, GOAL_DIM),
        "headings": rand(batch_size, views) * 6.28,
        "instr_tokens": torch.randn(batch_size, INSTRUCTION_TOKENS, MINILM_DIM, generator=generator),
        "instr_mask": torch.ones(batch_size, INSTRUCTION_TOKENS, dtype=torch.bool),
        "action": (rand(batch_size, cfg.horizon, 2) - 0.5) * cfg.waypoint_spacing,
        "distance": rand(batch_size) * 10.0, "stop": rand(batch_size) < 0.05,
    }


# ----- the implementation before the training-speed work, for --reference and the tests -----------

def reference_panoramas(self: StateEncoder, rgb, depth, headings, valid):
    """StateEncoder._panoramas as it was: the valid slots are always gathered and scattered back."""
    b, slots = rgb.shape[:2]
    idx = valid.flatten().nonzero().squeeze(-1)
    heads = headings[:, None].expand(b, slots, -1).reshape(b * slots, -1)
    flat_rgb = rgb.reshape(b * slots, *rgb.shape[2:]).float()
    flat_depth = depth.reshape(b * slots, *depth.shape[2:]).float()
    enc = self.encode_panoramas(flat_rgb[idx], flat_depth[idx], heads[idx])
    return enc.new_zeros(b * slots, *enc.shape[1:]).index_copy(0, idx, enc).view(b, slots, *enc.shape[1:])


def use_reference_implementation() -> None:
    """Switch this process to the previous implementation (StateEncoder's panorama path; the
    optimiser and EMA are chosen by `make_step`). Permanent for the process."""
    StateEncoder._panoramas = reference_panoramas


def make_step(policy: DifNavPolicy, batch: dict[str, torch.Tensor], generator: torch.Generator,
              reference: bool = False) -> tuple[Callable[[], torch.Tensor], torch.optim.Optimizer]:
    """One training step as `train` runs it (loss, backward, AdamW, EMA); returns (step, optimizer).
    reference: the per-parameter AdamW and EMA loops of the previous implementation."""
    from diffusers.training_utils import EMAModel

    trainable = [p for p in policy.parameters() if p.requires_grad]
    if reference:
        optimizer = torch.optim.AdamW(trainable, lr=1e-4, weight_decay=1e-6, foreach=False)
    else:
        optimizer = make_optimizer(trainable, 1e-4, 1e-6)
    ema = EMAModel(trainable, power=EMA_POWER, use_ema_warmup=True, foreach=not reference)
    distance = trains_distance(policy)

    def step() -> torch.Tensor:
        loss = policy.compute_loss(batch, generator=generator, distance=distance)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        ema.step(trainable)
        return loss.detach()

    return step, optimizer


def _clock(kind: str) -> Callable[[], float]:
    return time.process_time if kind == "cpu" else time.perf_counter


def _median_s(fn, repeats: int, clock: Callable[[], float], warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def _component_step(module: torch.nn.Module, args: tuple, kwargs: dict) -> Callable[[], None]:
    """Forward+backward of one module alone on the inputs it saw in a step (inputs that carried a
    gradient carry one again; every output gets a gradient of ones)."""
    def run() -> None:
        inputs = [a.detach().requires_grad_(a.requires_grad) if isinstance(a, torch.Tensor) and a.is_floating_point()
                  else a for a in args]
        outs = module(*inputs, **kwargs)
        outs = [o for o in (outs if isinstance(outs, tuple) else (outs,)) if o.requires_grad]
        torch.autograd.backward(outs, [torch.ones_like(o) for o in outs])
        module.zero_grad(set_to_none=True)

    return run


def breakdown(policy: DifNavPolicy, step: Callable[[], torch.Tensor], optimizer: torch.optim.Optimizer,
              step_s: float, repeats: int, clock: Callable[[], float]) -> list[tuple[str, float]]:
    """[(component, seconds)] of one step; 'rest' is the step's time minus the components'."""
    se = policy.state_encoder
    parts: dict[str, list[torch.nn.Module]] = {
        "depth CNN": [se.depth_cnn] if se.depth_cnn is not None else [],
        "rgb/depth/heading projections": [se.rgb_proj, se.depth_proj, se.angle_proj],
        "panorama transformer": [se.panorama_encoder],
        "instruction encoder": [se.instruction_encoder],
        "cross-modal layers": list(se.cross_layers),
        "action head (U-Net)": [getattr(policy.action_head, "noise_pred_net", policy.action_head)],
        "distance head": [policy.distance_head],
    }
    seen: dict[torch.nn.Module, tuple[tuple, dict]] = {}
    hooks = [m.register_forward_pre_hook(lambda mod, args, kwargs: seen.setdefault(mod, (args, kwargs)),
                                         with_kwargs=True)
             for modules in parts.values() for m in modules]
    try:
        step()
    finally:
        for h in hooks:
            h.remove()
    adamw = _median_s(optimizer.step, repeats, clock)  # while the step's gradients are there
    out = []
    for name, modules in parts.items():
        runs = [_component_step(m, *seen[m]) for m in modules if m in seen]
        if runs:
            out.append((name, sum(_median_s(r, repeats, clock) for r in runs)))
    out.append(("AdamW", adamw))
    # Negative when the components alone, cache-cold, take longer than inside the step.
    out.append(("rest (glue, losses, autograd)", step_s - sum(s for _, s in out)))
    return out


class Bench:
    """One policy, batch and step of the config, built once and timed as often as asked."""

    def __init__(self, config_spec: str | None, batch_size: int, threads: int, clock_kind: str,
                 reference: bool, freeze_depth_cnn: bool = False, train_only: list[str] | None = None):
        torch.set_num_threads(threads)
        if reference:
            use_reference_implementation()
        else:
            keep_freed_memory()
        spec = config_spec or package_share_file("config/bundled.json")
        config = read_checkpoint_config(spec) if str(spec).endswith(".pt") else load_config(spec)
        torch.manual_seed(0)
        self.batch_size = batch_size
        self.policy = DifNavPolicy(config).train()
        self.policy.fit_action_stats(torch.tensor([[[-0.6, -0.6]], [[0.6, 0.6]]]))
        # Random weights time the same as trained ones, hence trained=True for the checks.
        if freeze_depth_cnn:
            if self.policy.stop_encoder is not None:  # as train's warm start branches it off
                self.policy.stop_encoder.load_state_dict(self.policy.state_encoder.state_dict())
            frozen_depth_cnn(self.policy, trained=True, packed=True)
        for module in freeze_all_but(self.policy, train_only, trained=True):
            module.eval()
        generator = torch.Generator().manual_seed(0)
        batch = random_batch(self.policy, batch_size, generator, depth_features=freeze_depth_cnn)
        self.step, self.optimizer = make_step(self.policy, batch, generator, reference=reference)
        self.clock = _clock(clock_kind)

    def seconds(self, repeats: int) -> float:
        """Median seconds per step."""
        return _median_s(self.step, repeats, self.clock)

    def breakdown(self, step_s: float, repeats: int) -> list[tuple[str, float]]:
        return breakdown(self.policy, self.step, self.optimizer, step_s, repeats, self.clock)


def _reference_in_child(args) -> float:
    """Median seconds per step of the previous implementation, in a fresh process."""
    cmd = [sys.executable, "-m", "difnav_policy.bench_training", "--batch-size", str(args.batch_size),
           "--threads", str(args.threads), "--repeats", str(args.repeats), "--clock", args.clock,
           "--no-breakdown", "--implementation", "reference", "--json"]
    if args.config:
        cmd += ["--config", args.config]
    if args.freeze_depth_cnn:
        cmd.append("--freeze-depth-cnn")
    if args.train_only:
        cmd += ["--train-only", *args.train_only]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return float(json.loads(out.strip().splitlines()[-1])["seconds"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.bench_training", description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default=None,
                        help="cpu | paper | a DifNavConfig JSON | a checkpoint's config (.pt) (default config/bundled.json)")
    parser.add_argument("--freeze-depth-cnn", action="store_true",
                        help="time train --freeze-depth-cnn: the depth views as the frozen CNN's cached features")
    parser.add_argument("--train-only", nargs="+", default=None, metavar="MODULE",
                        help="time train --train-only MODULE...: every other top-level module fixed")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10, help="timed steps per measurement (median)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall time (default) or this process's CPU time")
    parser.add_argument("--reference", action="store_true",
                        help="also time the previous implementation (each time in a fresh child process, "
                             "alternating with this one's measurements) and print the ratio")
    parser.add_argument("--rounds", type=int, default=1,
                        help="with --reference: alternate reference and optimised measurements this often")
    parser.add_argument("--no-breakdown", action="store_true", help="skip the per-component breakdown")
    parser.add_argument("--implementation", choices=("optimised", "reference"), default="optimised",
                        help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    try:
        bench = Bench(args.config, args.batch_size, args.threads, args.clock, args.implementation == "reference",
                      args.freeze_depth_cnn, args.train_only)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    ours, theirs = [], []
    for _ in range(max(1, args.rounds) if args.reference else 1):
        if args.reference and args.implementation == "optimised":
            theirs.append(_reference_in_child(args))
        ours.append(bench.seconds(args.repeats))
    seconds = statistics.median(ours)
    if args.json:
        print(json.dumps({"seconds": seconds, "samples_per_s": args.batch_size / seconds}))
        return 0
    unit = "CPU ms" if args.clock == "cpu" else "ms"
    step = ("cached depth features" if args.freeze_depth_cnn else "depth images through the trained CNN") + \
        (f", training only {' '.join(args.train_only)}" if args.train_only else "") + \
        ("" if trains_distance(bench.policy) else ", no L_dist (it would train nothing)")
    print(f"{args.config or 'bundled.json'} ({step}): batch {args.batch_size}, {args.threads} threads: "
          f"{seconds * 1000:.0f} {unit} per step, {args.batch_size / seconds:.0f} samples/s ({args.implementation})")
    if theirs:
        ref = statistics.median(theirs)
        print(f"reference (previous implementation): {ref * 1000:.0f} {unit} per step, "
              f"{args.batch_size / ref:.0f} samples/s; speed-up x{ref / seconds:.2f}"
              + (f" (medians of {len(theirs)} alternating rounds)" if len(theirs) > 1 else ""))
    if not args.no_breakdown:
        for part, part_s in bench.breakdown(seconds, max(3, args.repeats // 2)):
            print(f"  {part:32s} {part_s * 1000:7.1f} {unit}  {100 * part_s / seconds:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
