"""Decision latency, parameter counts and FLOPs of the DifNav policy per config.

python -m difnav_policy.bench_latency [--configs bundled cpu paper] [--threads 2] [--repeats 20] [--reference]
    [--clock wall|cpu]

One decision at batch 1: frozen encoders on the current panorama (EfficientNet, depth
preprocessing), the state encoder over the current and 3 past panoramas, num_samples samples in
one batch through num_inference_steps U-Net calls, sample selection and the distance head. The
instruction is encoded once per episode and reported separately. A config is a preset (cpu,
paper), bundled (the package's config/bundled.json, the bundled checkpoint's), a DifNavConfig JSON
file or a checkpoint (.pt, with its trained weights); otherwise the weights are random: latency
and FLOPs do not depend on training.

--reference also times the previous inference path (DifNavPolicy.optimize_for_inference
(reference=True): the traced U-Net in diffusers' scheduler loop, the traced EfficientNet graph),
interleaved decision by decision with the fast path so that both see the same machine load, and
prints before / after, their ratio and the largest difference between the two paths' waypoints
for the same generator seed.

On a machine that other jobs load, wall time measures the load as much as the code: --threads 1
--clock cpu (the process's CPU time; with one thread, the single-core latency of a quiet machine)
gives steadier numbers for comparisons.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from .history import HistoryBuffer, build_policy_batch
from .model import DifNavConfig, DifNavPolicy
from .model.diffusion_head import DiffusionHead, select_sample

MODES = ("fast", "reference")


def _flops(fn) -> int:
    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def _stats(times: list[float]) -> dict[str, float]:
    a = np.asarray(times)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "min": float(a.min())}


def build_policy(name: str, **overrides) -> DifNavPolicy:
    """The policy of a preset, 'bundled', a config JSON or a checkpoint file (random weights
    except for a checkpoint)."""
    if name.endswith(".pt"):
        from .checkpoint import load_checkpoint

        policy, _ = load_checkpoint(name)
        if overrides:
            config = DifNavConfig.from_dict({**policy.config.to_dict(), **overrides})
            state = policy.state_dict()
            policy = DifNavPolicy(config)
            policy.load_state_dict(state)
        return policy.eval()
    from .model.config import load_config

    if name == "bundled":
        from .resources import package_share_file

        name = str(package_share_file("config/bundled.json"))
    config = load_config(name)
    config = DifNavConfig.from_dict({**config.to_dict(), **overrides})
    torch.manual_seed(0)
    return DifNavPolicy(config).eval()


def bench_config(name: str, repeats: int, num_samples: int, jit: bool, reference: bool = False,
                 clock: str = "wall", **overrides) -> dict:
    timer = time.process_time if clock == "cpu" else time.perf_counter

    def _timed(fn) -> float:
        t0 = timer()
        fn()
        return (timer() - t0) * 1000

    policy = build_policy(name, **overrides)
    config = policy.config
    rng = np.random.default_rng(0)
    v, (h, w) = config.num_views, config.rgb_hw
    rgb = torch.from_numpy(rng.integers(0, 256, (1, v, h, w, 3), dtype=np.uint8))
    depth = torch.from_numpy(rng.uniform(0.3, 8.0, (1, v, *config.depth_hw)).astype(np.float32))
    headings = np.arange(v) * 2 * np.pi / v
    instr_text = "Walk out of the bedroom, turn left into the hallway and stop at the top of the stairs."

    t0 = time.perf_counter()
    instr = policy.encode_instruction_frozen([instr_text])
    instr_first_ms = (time.perf_counter() - t0) * 1000
    instr_ms = _stats([_timed(lambda: policy.encode_instruction_frozen([instr_text])) for _ in range(3)])["median"]
    instr1 = {"tokens": instr["tokens"][0], "mask": instr["mask"][0]}

    # Both inference paths are built once; switching between them is then free.
    head = policy.action_head if isinstance(policy.action_head, DiffusionHead) else None
    rgb_enc = policy._frozen_encoder("rgb")
    fast_nets = {}
    modes = ("fast", "reference") if (jit and reference) else ("fast",)
    if jit:
        for mode in reversed(modes):
            policy.optimize_for_inference(num_samples, reference=(mode == "reference"))
            fast_nets[mode] = head._fast_net if head is not None else None

    def use(mode: str) -> None:
        if not jit:
            return
        if hasattr(rgb_enc, "enable_jit"):
            rgb_enc.enable_jit(True, reference=(mode == "reference"))
        if head is not None:
            head.set_fast_network(fast_nets[mode])

    feats = policy.encode_panorama_frozen(rgb, depth)
    history = HistoryBuffer(config.history_len, config.history_form, config.sparse_stride)
    for step in range(config.history_len):
        history.push({k: t[0] for k, t in feats.items()}, (step * 0.5, 0, 0, 0), step * 0.5, step)
    pose = (config.history_len * 0.5, 0, 0, 0)

    def make_batch(f):
        return build_policy_batch(f, history.select(), headings, instr1, pose, config.history_len * 0.5,
                                  config.history_len, config.effective_history_len)

    batch = make_batch(feats)
    gen = torch.Generator().manual_seed(0)
    results = {}
    with torch.inference_mode():
        s = policy.state(batch)
        waypoints = {}
        for mode in modes:
            use(mode)
            for _ in range(3):  # warm-up (the traced graphs optimise themselves on the first calls)
                policy.act(batch, num_samples=num_samples, generator=gen)
                policy.encode_panorama_frozen(rgb, depth)
            waypoints[mode] = policy.act(batch, num_samples=num_samples,
                                         generator=torch.Generator().manual_seed(1)).samples

        def decision():
            f = policy.encode_panorama_frozen(rgb, depth)
            return policy.act(make_batch(f), num_samples=num_samples, generator=gen)

        parts_fn = {
            "frozen_encoders": lambda: policy.encode_panorama_frozen(rgb, depth),
            "state_encoder": lambda: policy.state(batch),
            "sampling": lambda: select_sample(policy.action_head.sample(s, num_samples, gen),
                                              config.sample_selection, gen) if head is not None else None,
            "distance_head": lambda: policy.distance_head.decide(policy.stop_logit(batch, s)),
        }
        # Interleaved: every repeat times each mode once, so slow phases of a loaded machine hit both.
        times = {m: {"decision": [], **{p: [] for p in parts_fn}} for m in modes}
        for _ in range(repeats):
            for mode in modes:
                use(mode)
                times[mode]["decision"].append(_timed(decision))
                for part, fn in parts_fn.items():
                    times[mode][part].append(_timed(fn))
        for mode in modes:
            results[mode] = {"decision": _stats(times[mode]["decision"]),
                             "parts_ms": {p: _stats(times[mode][p])["median"] for p in parts_fn}}
    waypoint_diff = (float((waypoints["fast"] - waypoints["reference"]).abs().max())
                     if "reference" in waypoints else None)

    # FLOPs on the eager modules (the fast paths hide their operators from the counter).
    if head is not None:
        head.set_fast_network(None)
    if hasattr(rgb_enc, "enable_jit"):
        rgb_enc.enable_jit(False)
    with torch.inference_mode():
        flops = {
            "frozen_encoders": _flops(lambda: policy.encode_panorama_frozen(rgb, depth)),
            "state_encoder": _flops(lambda: policy.state(batch)),
            "sampling": _flops(lambda: policy.action_head.sample(s, num_samples, gen)) if head is not None else 0,
            # the distance head, on the stop encoder's own pass where the config has one
            "stop": _flops(lambda: policy.stop_logit(batch, s)),
        }
    trainable = sum(p.numel() for p in policy.parameters() if p.requires_grad)
    frozen = policy.frozen_parameter_count()
    return {
        "config": Path(name).name, "modes": results, "waypoint_diff_m": waypoint_diff,
        "instruction_ms": instr_ms, "instruction_first_ms": instr_first_ms, "trainable_params": trainable,
        "frozen_params": frozen, "total_params": trainable + frozen, "flops": flops, "num_samples": num_samples,
        "steps": config.num_inference_steps, "scheduler": config.scheduler, "views": v, "rgb_hw": config.rgb_hw,
        "rgb_input": config.rgb_input_size, "hidden": config.hidden_size,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=["bundled", "cpu", "paper"],
                        help="presets (cpu, paper), bundled, DifNavConfig JSON files or checkpoints (.pt)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--num-samples", type=int, default=8)
    parser.add_argument("--no-jit", action="store_true", help="eager mode only (no inference copies of the U-Net / EfficientNet)")
    parser.add_argument("--reference", action="store_true",
                        help="also time the previous inference path (traced U-Net + diffusers scheduler, traced "
                             "EfficientNet) and print before / after")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall: latency; cpu: the process's CPU time (steadier on a loaded machine, with --threads 1)")
    parser.add_argument("--scheduler", choices=["ddpm", "ddim"], default=None, help="default: the config's")
    parser.add_argument("--steps", type=int, default=None, help="denoising steps (DDIM may use fewer than 10); default: the config's")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    overrides = {k: v for k, v in (("scheduler", args.scheduler), ("num_inference_steps", args.steps)) if v is not None}
    print(f"torch {torch.__version__}, {args.threads} threads, inference copies {'off' if args.no_jit else 'on'}, "
          f"{args.repeats} decisions per path, {'process CPU time' if args.clock == 'cpu' else 'wall time'}")
    for name in args.configs:
        r = bench_config(name, args.repeats, args.num_samples, not args.no_jit, args.reference, args.clock, **overrides)
        print(f"\n[{r['config']}] hidden {r['hidden']}, {r['views']} views {r['rgb_hw'][0]}x{r['rgb_hw'][1]} "
              f"(RGB encoder input {r['rgb_input']}), {r['num_samples']} samples x {r['steps']} {r['scheduler']} steps")
        modes = r["modes"]
        for mode, m in modes.items():
            label = {"fast": "after " if "reference" in modes else "", "reference": "before"}[mode]
            d = m["decision"]
            print(f"  {label}decision latency: median {d['median']:.1f} ms, p95 {d['p95']:.1f} ms, min {d['min']:.1f} ms"
                  + (" (previous path: traced U-Net + diffusers scheduler, traced EfficientNet)" if mode == "reference" else ""))
            print("    " + ", ".join(f"{part} {ms:.1f}" for part, ms in m["parts_ms"].items()) + " ms (medians)")
        if "reference" in modes:
            ref, fast = modes["reference"], modes["fast"]
            print(f"  speed-up: median {ref['decision']['median'] / fast['decision']['median']:.2f}x, "
                  f"p95 {ref['decision']['p95'] / fast['decision']['p95']:.2f}x; "
                  + ", ".join(f"{p} {ref['parts_ms'][p] / max(fast['parts_ms'][p], 1e-6):.1f}x"
                              for p in ("frozen_encoders", "sampling")))
            print(f"  largest waypoint difference fast vs reference (same seed): {r['waypoint_diff_m']:.2e} m")
        print(f"  instruction (once per episode): {r['instruction_ms']:.1f} ms "
              f"(first call incl. loading {r['instruction_first_ms']:.0f} ms)")
        print(f"  parameters: total {r['total_params'] / 1e6:.2f} M, trainable {r['trainable_params'] / 1e6:.2f} M, "
              f"frozen {r['frozen_params'] / 1e6:.2f} M")
        total_flops = sum(r["flops"].values())
        print(f"  FLOPs per decision: {total_flops / 1e9:.2f} G (" + ", ".join(
            f"{k} {v / 1e9:.2f} G" for k, v in r["flops"].items()) + ")")


if __name__ == "__main__":
    main()
