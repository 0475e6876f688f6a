"""Training throughput with cached features: samples per second of one optimiser step.

python -m difnav_policy.bench_training [--config PATH|cpu|paper] [--batch-size 64] [--threads 2]

A step is what `train` does per batch once the frozen features are cached: the state encoder
(with the trainable depth CNN) over the current and 3 past panoramas, the diffusion and distance
losses, backward, AdamW. The batch is random features of the config's shapes (throughput does
not depend on their values). The depth CNN's own forward and backward is timed apart, since it
is the one part that a frozen depth representation would move into the cache.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from .history import GOAL_DIM, HISTORY_GEOMETRY_DIM, PROGRESS_DIM
from .model.encoders import MINILM_DIM
from .model.policy import DifNavPolicy
from .resources import package_share_file
from .training.train import load_config

INSTRUCTION_TOKENS = 40  # typical procedural instruction length in MiniLM tokens


def random_batch(policy: DifNavPolicy, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
    cfg = policy.config
    slots, views = 1 + cfg.effective_history_len, cfg.num_views
    rgb_dim = policy.state_encoder.rgb_proj.linear.in_features
    size = cfg.depth_input_size
    rand = lambda *shape: torch.rand(*shape, generator=generator)  # noqa: E731
    return {
        "pano_rgb": rand(batch_size, slots, views, rgb_dim),
        "pano_depth": rand(batch_size, slots, views, 1, size, size),
        "history_mask": torch.ones(batch_size, slots - 1, dtype=torch.bool),
        "history_geometry": rand(batch_size, slots - 1, HISTORY_GEOMETRY_DIM),
        "progress": rand(batch_size, PROGRESS_DIM), "goal": rand(batch_size, GOAL_DIM),
        "headings": rand(batch_size, views) * 6.28,
        "instr_tokens": torch.randn(batch_size, INSTRUCTION_TOKENS, MINILM_DIM, generator=generator),
        "instr_mask": torch.ones(batch_size, INSTRUCTION_TOKENS, dtype=torch.bool),
        "action": (rand(batch_size, cfg.horizon, 2) - 0.5) * cfg.waypoint_spacing,
        "distance": rand(batch_size) * 10.0, "stop": rand(batch_size) < 0.05,
    }


def _median_s(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.bench_training", description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default=None, help="cpu | paper | a DifNavConfig JSON (default config/bundled.json)")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = load_config(args.config or package_share_file("config/bundled.json"))
    policy = DifNavPolicy(config).train()
    policy.fit_action_stats(torch.tensor([[[-0.6, -0.6]], [[0.6, 0.6]]]))
    generator = torch.Generator().manual_seed(0)
    batch = random_batch(policy, args.batch_size, generator)
    trainable = [p for p in policy.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=1e-4)

    def step():
        loss = policy.compute_loss(batch, generator=generator)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    seconds = _median_s(step, args.repeats)
    line = (f"{args.config or 'bundled.json'}: batch {args.batch_size}, {args.threads} threads: "
            f"{seconds * 1000:.0f} ms per step, {args.batch_size / seconds:.0f} samples/s")
    cnn = policy.state_encoder.depth_cnn
    if cnn is not None:
        depth = batch["pano_depth"].flatten(0, 2)

        def depth_step():
            cnn(depth).sum().backward()

        cnn_seconds = _median_s(depth_step, args.repeats)
        line += f"; depth CNN forward+backward {cnn_seconds * 1000:.0f} ms ({100 * cnn_seconds / seconds:.0f} %)"
    print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
