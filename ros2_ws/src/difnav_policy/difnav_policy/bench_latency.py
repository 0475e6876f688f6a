"""Decision latency, parameter counts and FLOPs of the DifNav policy per config.

python -m difnav_policy.bench_latency [--configs cpu paper] [--threads 2] [--repeats 10]

One decision at batch 1: frozen encoders on the current panorama (EfficientNet, depth
preprocessing), the state encoder over the current and 3 past panoramas, num_samples samples in
one batch through num_inference_steps U-Net calls, sample selection and the distance head. The
instruction is encoded once per episode and reported separately. Random weights: latency and
FLOPs do not depend on training.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from .history import HistoryBuffer, build_policy_batch
from .model import DifNavConfig, DifNavPolicy
from .model.diffusion_head import DiffusionHead, select_sample


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def _flops(fn) -> int:
    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def bench_config(name: str, repeats: int, num_samples: int, jit: bool, **overrides) -> dict:
    config = DifNavConfig.preset(name, **overrides)
    torch.manual_seed(0)
    policy = DifNavPolicy(config).eval()
    rng = np.random.default_rng(0)
    v, (h, w) = config.num_views, config.rgb_hw
    rgb = torch.from_numpy(rng.integers(0, 256, (1, v, h, w, 3), dtype=np.uint8))
    depth = torch.from_numpy(rng.uniform(0.3, 8.0, (1, v, *config.depth_hw)).astype(np.float32))
    headings = np.arange(v) * 2 * np.pi / v
    instr_text = "Walk out of the bedroom, turn left into the hallway and stop at the top of the stairs."

    t0 = time.perf_counter()
    instr = policy.encode_instruction_frozen([instr_text])
    instr_first_ms = (time.perf_counter() - t0) * 1000
    instr_ms = _median_ms(lambda: policy.encode_instruction_frozen([instr_text]), 3)
    instr1 = {"tokens": instr["tokens"][0], "mask": instr["mask"][0]}
    if jit:
        policy.optimize_for_inference(num_samples)

    feats = policy.encode_panorama_frozen(rgb, depth)
    history = HistoryBuffer(config.history_len, config.history_form)
    for step in range(config.history_len):
        history.push({k: t[0] for k, t in feats.items()}, (step * 0.5, 0, 0, 0), step * 0.5, step)
    pose = (config.history_len * 0.5, 0, 0, 0)

    def make_batch(f):
        return build_policy_batch(f, history.select(), headings, instr1, pose, config.history_len * 0.5,
                                  config.history_len, config.effective_history_len)

    batch = make_batch(feats)
    gen = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        for _ in range(3):
            policy.act(batch, num_samples=num_samples, generator=gen)
            policy.encode_panorama_frozen(rgb, depth)
        s = policy.state(batch)

        def decision():
            f = policy.encode_panorama_frozen(rgb, depth)
            return policy.act(make_batch(f), num_samples=num_samples, generator=gen)

        parts = {
            "frozen_encoders": _median_ms(lambda: policy.encode_panorama_frozen(rgb, depth), repeats),
            "state_encoder": _median_ms(lambda: policy.state(batch), repeats),
            "sampling": _median_ms(lambda: select_sample(policy.action_head.sample(s, num_samples, gen),
                                                         config.sample_selection, gen), repeats),
            "distance_head": _median_ms(lambda: policy.distance_head.decide(policy.distance_head(s)), repeats),
        }
        total = _median_ms(decision, repeats)

    # FLOPs on the eager modules (traced graphs hide their operators from the counter).
    if isinstance(policy.action_head, DiffusionHead):
        policy.action_head.set_fast_network(None)
    rgb_enc = policy._frozen_encoder("rgb")
    if hasattr(rgb_enc, "enable_jit"):
        rgb_enc.enable_jit(False)
    with torch.inference_mode():
        flops = {
            "frozen_encoders": _flops(lambda: policy.encode_panorama_frozen(rgb, depth)),
            "state_encoder": _flops(lambda: policy.state(batch)),
            "sampling": _flops(lambda: policy.action_head.sample(s, num_samples, gen)),
        }
    trainable = sum(p.numel() for p in policy.parameters() if p.requires_grad)
    frozen = policy.frozen_parameter_count()
    return {
        "config": name, "parts_ms": parts, "decision_ms": total, "instruction_ms": instr_ms,
        "instruction_first_ms": instr_first_ms, "trainable_params": trainable, "frozen_params": frozen,
        "total_params": trainable + frozen, "flops": flops, "num_samples": num_samples,
        "steps": config.num_inference_steps, "scheduler": config.scheduler, "views": v, "rgb_hw": config.rgb_hw,
        "rgb_input": config.rgb_input_size, "hidden": config.hidden_size,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=["cpu", "paper"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--num-samples", type=int, default=8)
    parser.add_argument("--no-jit", action="store_true", help="eager mode only (no traced U-Net / EfficientNet)")
    parser.add_argument("--scheduler", choices=["ddpm", "ddim"], default="ddpm")
    parser.add_argument("--steps", type=int, default=10, help="denoising steps (DDIM may use fewer than 10)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, JIT {'off' if args.no_jit else 'on'}, "
          f"median of {args.repeats}")
    for name in args.configs:
        r = bench_config(name, args.repeats, args.num_samples, not args.no_jit,
                         scheduler=args.scheduler, num_inference_steps=args.steps)
        print(f"\n[{name}] hidden {r['hidden']}, {r['views']} views {r['rgb_hw'][0]}x{r['rgb_hw'][1]} "
              f"(RGB encoder input {r['rgb_input']}), {r['num_samples']} samples x {r['steps']} {r['scheduler']} steps")
        print(f"  decision latency (median): {r['decision_ms']:.1f} ms")
        for part, ms in r["parts_ms"].items():
            print(f"    {part:<16} {ms:8.1f} ms")
        print(f"  instruction (once per episode): {r['instruction_ms']:.1f} ms "
              f"(first call incl. loading {r['instruction_first_ms']:.0f} ms)")
        print(f"  parameters: total {r['total_params'] / 1e6:.2f} M, trainable {r['trainable_params'] / 1e6:.2f} M, "
              f"frozen {r['frozen_params'] / 1e6:.2f} M")
        total_flops = sum(r["flops"].values())
        print(f"  FLOPs per decision: {total_flops / 1e9:.2f} G (" + ", ".join(
            f"{k} {v / 1e9:.2f} G" for k, v in r["flops"].items()) + ")")


if __name__ == "__main__":
    main()
