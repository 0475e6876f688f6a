"""Decision latency, parameter counts and FLOPs of the DifNav policy per config.

python -m difnav_policy.bench_latency [--configs CONFIG ...] [--against REV] [--threads 2] [--repeats 20]
    [--num-samples N] [--reference] [--clock wall|cpu]

With no --configs it times the bundled checkpoint (checkpoints/difnav_default.pt, its trained
weights) at the samples per decision its config says (num_samples; --num-samples overrides it for
every config), so that bundling a slower model shows at once. --against REV also times the bundled
checkpoint as git revision REV holds it (git show REV:ros2_ws/src/difnav_policy/checkpoints/
difnav_default.pt, at its own num_samples), interleaved decision by decision with the configs so
that both see the same machine load, and prints the ratio of the median decision latencies
(config / REV) beside both FLOPs per decision: the ratio in one command.

One decision at batch 1: frozen encoders on the current panorama (EfficientNet, depth
preprocessing), the state encoder over the current and 3 past panoramas, num_samples samples in
one batch through num_inference_steps U-Net calls, sample selection and the distance head. The
instruction is encoded once per episode and reported separately. A config is a preset (cpu,
paper), bundled (the package's config/bundled.json, the bundled checkpoint's config, random
weights), a DifNavConfig JSON file or a checkpoint (.pt, with its trained weights); otherwise the
weights are random: latency and FLOPs do not depend on training.

FLOPs per decision: torch.utils.flop_counter.FlopCounterMode over one whole decision on the eager
modules (the inference copies hide their operators from the counter), i.e. frozen encoders,
state encoder, all num_inference_steps U-Net calls for the num_samples samples, sample selection,
the distance head (and the stop encoder where the config has one) and the goal head; the parts
are printed beside it (sampling as the rest of the decision, so the U-Net runs under the slow
counter once); the counter counts
matrix multiplications, convolutions and attention at 2 FLOPs per multiply-add and leaves out
elementwise operations (activations, normalisation, the scheduler's arithmetic) and the
once-per-episode instruction encoding.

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
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from . import resources
from .history import HistoryBuffer, build_policy_batch
from .model import DifNavConfig, DifNavPolicy
from .model.diffusion_head import DiffusionHead, select_sample

MODES = ("fast", "reference")
# The bundled checkpoint's path in the repository, the one --against reads at a git revision.
CHECKPOINT_IN_GIT = f"ros2_ws/src/difnav_policy/checkpoints/{resources.BUNDLED_CHECKPOINT}"


class BenchError(RuntimeError):
    """A config or revision the benchmark cannot time (main exits 2 with its message)."""


def _flops(fn) -> int:
    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return counter.get_total_flops()


def _stats(times: list[float]) -> dict[str, float]:
    a = np.asarray(times)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "min": float(a.min())}


def _git(repo: Path, *args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, **kwargs)


def source_repository() -> Path:
    """The git checkout this source runs from (colcon --symlink-install links into it), else
    $DIFNAV_ROOT's."""
    for start in (Path(__file__).resolve().parent, os.environ.get("DIFNAV_ROOT")):
        if start is None:
            continue
        try:
            r = _git(Path(start), "rev-parse", "--show-toplevel", text=True)
        except OSError as exc:
            raise BenchError(f"--against needs git: {exc}") from exc
        if r.returncode == 0:
            return Path(r.stdout.strip())
    raise BenchError("--against needs the git checkout of the project (this source is not in one; "
                     "set DIFNAV_ROOT or pass --repo)")


def checkpoint_at_revision(rev: str, out_dir, repo=None, path: str = CHECKPOINT_IN_GIT) -> Path:
    """The bundled checkpoint as git revision rev holds it, written into out_dir (git show rev:path).
    BenchError, naming git fetch --unshallow, when the revision or the file is not in the clone."""
    repo = Path(repo) if repo is not None else source_repository()
    if _git(repo, "rev-parse", "--git-dir").returncode != 0:
        raise BenchError(f"--against: {repo} is not a git checkout")
    shallow = _git(repo, "rev-parse", "--is-shallow-repository", text=True).stdout.strip() == "true"
    hint = ("this clone is shallow: `git fetch --unshallow` fetches the history" if shallow else
            "a shallow or partial clone lacks older history: `git fetch --unshallow`")
    commit = _git(repo, "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}", text=True)
    if commit.returncode != 0:
        raise BenchError(f"--against: revision {rev!r} is not in the git history of {repo} ({hint})")
    sha = commit.stdout.strip()
    if _git(repo, "cat-file", "-e", f"{sha}:{path}").returncode != 0:
        raise BenchError(f"--against: revision {rev} ({sha[:10]}) has no {path} (a revision from before the "
                         f"checkpoint was bundled? or {hint})")
    out = Path(out_dir) / f"{Path(path).stem}@{sha[:10]}.pt"
    with open(out, "wb") as f:
        shown = subprocess.run(["git", "-C", str(repo), "show", f"{sha}:{path}"], stdout=f, stderr=subprocess.PIPE)
    if shown.returncode != 0:
        raise BenchError(f"--against: git show {sha[:10]}:{path} failed: "
                         f"{shown.stderr.decode(errors='replace').strip()}")
    with open(out, "rb") as f:
        if f.read(40).startswith(b"version https://git-lfs"):
            raise BenchError(f"--against: {path} at {rev} is a Git LFS pointer, not the checkpoint (git lfs fetch)")
    return out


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
        name = str(resources.package_share_file("config/bundled.json"))
    config = load_config(name)
    config = DifNavConfig.from_dict({**config.to_dict(), **overrides})
    torch.manual_seed(0)
    return DifNavPolicy(config).eval()


class _Subject:
    """One config's decision, set up for timing: its paths (fast, and reference with --reference)
    built and warmed up, the timed parts, the times so far."""

    def __init__(self, name: str, num_samples: int | None, jit: bool, reference: bool = False,
                 label: str | None = None, **overrides):
        self.name, self.label, self.jit = name, label or Path(name).name, jit
        policy = self.policy = build_policy(name, **overrides)
        config = self.config = policy.config
        self.samples_from_config = num_samples is None
        self.num_samples = n = config.num_samples if num_samples is None else int(num_samples)
        rng = np.random.default_rng(0)
        v, (h, w) = config.num_views, config.rgb_hw
        rgb = self.rgb = torch.from_numpy(rng.integers(0, 256, (1, v, h, w, 3), dtype=np.uint8))
        depth = self.depth = torch.from_numpy(rng.uniform(0.3, 8.0, (1, v, *config.depth_hw)).astype(np.float32))
        headings = np.arange(v) * 2 * np.pi / v
        instr_text = "Walk out of the bedroom, turn left into the hallway and stop at the top of the stairs."

        t0 = time.perf_counter()
        instr = policy.encode_instruction_frozen([instr_text])
        self.instr_first_ms = (time.perf_counter() - t0) * 1000
        instr_times = []
        for _ in range(3):
            t0 = time.perf_counter()
            policy.encode_instruction_frozen([instr_text])
            instr_times.append((time.perf_counter() - t0) * 1000)
        self.instr_ms = _stats(instr_times)["median"]
        instr1 = {"tokens": instr["tokens"][0], "mask": instr["mask"][0]}

        # Both inference paths are built once; switching between them is then free.
        self.head = head = policy.action_head if isinstance(policy.action_head, DiffusionHead) else None
        self.rgb_enc = policy._frozen_encoder("rgb")
        self.fast_nets = {}
        self.modes = ("fast", "reference") if (jit and reference) else ("fast",)
        if jit:
            for mode in reversed(self.modes):
                policy.optimize_for_inference(n, reference=(mode == "reference"))
                self.fast_nets[mode] = head._fast_net if head is not None else None

        feats = policy.encode_panorama_frozen(rgb, depth)
        history = HistoryBuffer(config.history_len, config.history_form, config.sparse_stride)
        for step in range(config.history_len):
            history.push({k: t[0] for k, t in feats.items()}, (step * 0.5, 0, 0, 0), step * 0.5, step)
        pose = (config.history_len * 0.5, 0, 0, 0)

        def make_batch(f):
            return build_policy_batch(f, history.select(), headings, instr1, pose, config.history_len * 0.5,
                                      config.history_len, config.effective_history_len)

        batch = self.batch = make_batch(feats)
        gen = self.gen = torch.Generator().manual_seed(0)
        self.waypoints = {}
        with torch.inference_mode():
            s = self.s = policy.state(batch)
            for mode in self.modes:
                self.use(mode)
                for _ in range(3 if jit else 1):  # warm-up (the traced graphs optimise themselves on the first calls)
                    policy.act(batch, num_samples=n, generator=gen)
                    policy.encode_panorama_frozen(rgb, depth)
                self.waypoints[mode] = policy.act(batch, num_samples=n,
                                                  generator=torch.Generator().manual_seed(1)).samples

        def decision():
            f = policy.encode_panorama_frozen(rgb, depth)
            return policy.act(make_batch(f), num_samples=n, generator=gen)

        self.decision = decision
        self.parts_fn = {
            "frozen_encoders": lambda: policy.encode_panorama_frozen(rgb, depth),
            "state_encoder": lambda: policy.state(batch),
            "sampling": lambda: select_sample(policy.action_head.sample(s, n, gen),
                                              config.sample_selection, gen) if head is not None else None,
            "distance_head": lambda: policy.distance_head.decide(policy.stop_logit(batch, s)),
        }
        self.times = {m: {"decision": [], **{p: [] for p in self.parts_fn}} for m in self.modes}

    def use(self, mode: str) -> None:
        if not self.jit:
            return
        if hasattr(self.rgb_enc, "enable_jit"):
            self.rgb_enc.enable_jit(True, reference=(mode == "reference"))
        if self.head is not None:
            self.head.set_fast_network(self.fast_nets[mode])

    def time_once(self, timed) -> None:
        """One decision and each part once, per path."""
        with torch.inference_mode():
            for mode in self.modes:
                self.use(mode)
                self.times[mode]["decision"].append(timed(self.decision))
                for part, fn in self.parts_fn.items():
                    self.times[mode][part].append(timed(fn))

    def result(self) -> dict:
        policy, config, head, n = self.policy, self.config, self.head, self.num_samples
        results = {mode: {"decision": _stats(self.times[mode]["decision"]),
                          "decision_ms": list(self.times[mode]["decision"]),
                          "parts_ms": {p: _stats(self.times[mode][p])["median"] for p in self.parts_fn}}
                   for mode in self.modes}
        waypoint_diff = (float((self.waypoints["fast"] - self.waypoints["reference"]).abs().max())
                         if "reference" in self.waypoints else None)
        # FLOPs on the eager modules (the fast paths hide their operators from the counter).
        if head is not None:
            head.set_fast_network(None)
        if hasattr(self.rgb_enc, "enable_jit"):
            self.rgb_enc.enable_jit(False)
        rgb, depth, batch, s, gen = self.rgb, self.depth, self.batch, self.s, self.gen
        with torch.inference_mode():
            # One whole decision is counted; its parts but the sampling are counted on their own
            # and the sampling (all U-Net steps of all samples, the selection) is the rest, so that
            # the U-Net, the slow part under the counter, runs under it once.
            decision_flops = _flops(self.decision)
            encoded = policy.state_encoder.encode(batch)
            flops = {
                "frozen_encoders": _flops(lambda: policy.encode_panorama_frozen(rgb, depth)),
                "state_encoder": _flops(lambda: policy.state(batch)),
                "sampling": 0,
                # the distance head, on the stop encoder's own pass where the config has one
                "stop": _flops(lambda: policy.stop_logit(batch, s)),
                "goal_head": _flops(lambda: policy.goal_distance(encoded)),  # 0 without one
            }
            flops["sampling"] = decision_flops - sum(flops.values())
        self.use(self.modes[0])
        trainable = sum(p.numel() for p in policy.parameters() if p.requires_grad)
        frozen = policy.frozen_parameter_count()
        return {
            "config": self.label, "path": self.name, "modes": results, "waypoint_diff_m": waypoint_diff,
            "instruction_ms": self.instr_ms, "instruction_first_ms": self.instr_first_ms,
            "trainable_params": trainable, "frozen_params": frozen, "total_params": trainable + frozen,
            "flops": flops, "decision_flops": decision_flops, "num_samples": n,
            "num_samples_from_config": self.samples_from_config,
            "steps": config.num_inference_steps, "scheduler": config.scheduler, "views": config.num_views,
            "rgb_hw": config.rgb_hw, "rgb_input": config.rgb_input_size, "hidden": config.hidden_size,
        }


def bench_configs(names, repeats: int, num_samples: int | None = None, jit: bool = True, reference: bool = False,
                  clock: str = "wall", labels=None, **overrides) -> list[dict]:
    """Time several configs interleaved: every repeat times one decision (and each part) of each
    config and path in turn, so that slow phases of a loaded machine hit all of them.
    num_samples None: each config's own num_samples."""
    timer = time.process_time if clock == "cpu" else time.perf_counter

    def timed(fn) -> float:
        t0 = timer()
        fn()
        return (timer() - t0) * 1000

    labels = list(labels) if labels is not None else [None] * len(names)
    subjects = [_Subject(str(name), num_samples, jit, reference, label=label, **overrides)
                for name, label in zip(names, labels)]
    for _ in range(repeats):
        for subject in subjects:
            subject.time_once(timed)
    return [subject.result() for subject in subjects]


def bench_config(name: str, repeats: int, num_samples: int | None, jit: bool, reference: bool = False,
                 clock: str = "wall", **overrides) -> dict:
    """One config's timings (bench_configs of one)."""
    return bench_configs([name], repeats, num_samples, jit, reference, clock, **overrides)[0]


def _print_result(r: dict) -> None:
    samples = "its config's num_samples" if r["num_samples_from_config"] else "--num-samples"
    print(f"\n[{r['config']}] hidden {r['hidden']}, {r['views']} views {r['rgb_hw'][0]}x{r['rgb_hw'][1]} "
          f"(RGB encoder input {r['rgb_input']}), {r['num_samples']} samples ({samples}) x {r['steps']} "
          f"{r['scheduler']} steps")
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
    print(f"  FLOPs per decision: {r['decision_flops'] / 1e9:.2f} G (frozen encoders, state encoder, "
          f"{r['num_samples']} samples x {r['steps']} U-Net steps, selection, distance and goal heads; matmuls, "
          f"convolutions and attention; parts: " + ", ".join(f"{k} {v / 1e9:.2f} G" for k, v in r["flops"].items()) + ")")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=None,
                        help="presets (cpu, paper), bundled (config/bundled.json, random weights), DifNavConfig "
                             "JSON files or checkpoints (.pt); default: the bundled checkpoint "
                             "(checkpoints/difnav_default.pt)")
    parser.add_argument("--against", metavar="REV", default=None,
                        help="also time the bundled checkpoint of git revision REV, interleaved with the configs, "
                             "and print the ratio of median latencies (config / REV)")
    parser.add_argument("--repo", default=None,
                        help="the git checkout --against reads (default: the one holding this source)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--num-samples", type=int, default=None,
                        help="samples per decision for every config (default: each config's num_samples)")
    parser.add_argument("--no-jit", action="store_true", help="eager mode only (no inference copies of the U-Net / EfficientNet)")
    parser.add_argument("--reference", action="store_true",
                        help="also time the previous inference path (traced U-Net + diffusers scheduler, traced "
                             "EfficientNet) and print before / after")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall: latency; cpu: the process's CPU time (steadier on a loaded machine, with --threads 1)")
    parser.add_argument("--scheduler", choices=["ddpm", "ddim"], default=None, help="default: the config's")
    parser.add_argument("--steps", type=int, default=None, help="denoising steps (DDIM may use fewer than 10); default: the config's")
    args = parser.parse_args(argv)
    if args.num_samples is not None and args.num_samples < 1:
        parser.error(f"--num-samples must be >= 1, got {args.num_samples}")
    names = list(args.configs) if args.configs else [str(resources.default_checkpoint_path())]
    labels = [None] * len(names)
    with tempfile.TemporaryDirectory(prefix="difnav_bench_") as tmp:
        if args.against is not None:
            try:
                against = checkpoint_at_revision(args.against, tmp, args.repo)
            except BenchError as exc:
                parser.error(str(exc))
            names.append(str(against))
            labels.append(f"{resources.BUNDLED_CHECKPOINT} at {args.against}")
        for name in names:
            if name.endswith(".pt") and not Path(name).is_file():
                parser.error(f"checkpoint not found: {name}")
        torch.set_num_threads(args.threads)
        overrides = {k: v for k, v in (("scheduler", args.scheduler), ("num_inference_steps", args.steps)) if v is not None}
        print(f"torch {torch.__version__}, {args.threads} threads, inference copies {'off' if args.no_jit else 'on'}, "
              f"{args.repeats} decisions per path, {'process CPU time' if args.clock == 'cpu' else 'wall time'}"
              + (f", interleaved across {len(names)} configs" if len(names) > 1 else ""))
        results = bench_configs(names, args.repeats, args.num_samples, not args.no_jit, args.reference, args.clock,
                                labels=labels, **overrides)
    for r in results:
        _print_result(r)
    if args.against is not None:
        base = results[-1]
        b_ms, b_flops = base["modes"]["fast"]["decision"]["median"], base["decision_flops"]
        print(f"\nagainst {args.against} ({base['num_samples']} samples): median {b_ms:.1f} ms, "
              f"{b_flops / 1e9:.2f} GFLOPs per decision")
        for r in results[:-1]:
            ms = r["modes"]["fast"]["decision"]["median"]
            # Repeat i timed both one after the other: the ratio within a repeat cancels slow phases.
            paired = float(np.median(np.asarray(r["modes"]["fast"]["decision_ms"])
                                     / np.asarray(base["modes"]["fast"]["decision_ms"])))
            print(f"  {r['config']} ({r['num_samples']} samples): median {ms:.1f} ms, "
                  f"{r['decision_flops'] / 1e9:.2f} GFLOPs; ratio new / {args.against}: latency {ms / b_ms:.2f}x "
                  f"(of the medians; median of the {len(r['modes']['fast']['decision_ms'])} interleaved pairs "
                  f"{paired:.2f}x), FLOPs {r['decision_flops'] / max(b_flops, 1):.2f}x")


if __name__ == "__main__":
    main()
