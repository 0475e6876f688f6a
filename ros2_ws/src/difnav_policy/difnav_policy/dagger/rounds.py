"""`ros2 run difnav_policy dagger`: the paper's training protocol, end to end.

    collect   episodes with the simulator, (navigator,) and dagger_expert as separate processes,
              one bag per episode; alpha 1 without a checkpoint records expert demonstrations,
              alpha < 1 without one rolls out the bundled checkpoint (as the navigator would)
    run       DAgger rounds from an initial (BC) checkpoint: each round collects E episodes with
              the current policy and expert probability alpha, aggregates every bag so far,
              fine-tunes from the previous checkpoint and evaluates on a held-out split
    pipeline  expert demonstrations -> BC -> DAgger rounds -> final fine-tune on the aggregate

Round state lives in <out>/state.json: an interrupted run resumes where it stopped. Per-round
metrics go to <out>/rounds.json, rounds.md and rounds.png.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path

from tqdm import tqdm

from difnav_policy.dagger.mixing import alpha_for_round
from difnav_policy.evaluation import report
from difnav_policy.evaluation.evaluate import (checkpoint_observation, evaluate, run_episodes,
                                               select_episodes, simulator_params)
from difnav_policy.evaluation.stack import Stack, wait_for
from difnav_policy.resources import default_checkpoint_path
from difnav_policy.training.train import load_config


def collect(dataset: Path, split: str, episode_ids, bag_dir: Path, alpha: float,
            checkpoint: Path | None, out_dir: Path, seed: int = 0, observation=None,
            storage: str = "mcap", max_steps: int = 0, timeout: float = 600.0):
    """Runs episodes with dagger_expert recording one bag each; returns the runs and failures."""
    if checkpoint is None and alpha != 1.0:
        raise ValueError("without a checkpoint only expert demonstrations (alpha 1) can be recorded")
    if observation is None:
        observation = checkpoint_observation(checkpoint) if checkpoint else \
            config_observation(load_config("cpu"))
    _, episodes = select_episodes(dataset, split, None, None, episode_ids)
    bag_dir.mkdir(parents=True, exist_ok=True)
    with Stack(out_dir / "logs") as stack:
        sim_params = simulator_params(dataset, split, observation, seed, max_steps)

        def restart_simulator():
            stack.processes["simulator"].restart()

        stack.start("simulator", "difnav_sim", "simulator", params=sim_params)
        if checkpoint is not None:
            stack.start("navigator", "difnav_policy", "navigator",
                        # The expert may replace a stop by its waypoint: the episode goes on.
                        params={"checkpoint": str(checkpoint), "seed": seed,
                                "idle_after_stop": False},
                        remaps={"waypoint_goal": "policy/waypoint_goal", "stop": "policy/stop"})
        stack.start("dagger_expert", "difnav_policy", "dagger_expert",
                    params={"alpha": float(alpha), "bag_dir": str(bag_dir), "seed": seed,
                            "storage": storage, "expert_only": checkpoint is None,
                            "oracle_radius": float(observation["oracle_radius"])})
        began = time.monotonic()
        runs, failures = run_episodes(stack, episodes, split, timeout,
                                      f"collect alpha={alpha:g}", restart_simulator,
                                      navigator=checkpoint is not None)
        # The expert writes the last result and closes its bag just after the runner saw it.
        wait_for(lambda: not recording(bag_dir), 15.0)
        wall = time.monotonic() - began
    return runs, failures, wall


def collect_checkpoint(alpha: float, checkpoint: Path | None) -> Path | None:
    """The policy `dagger collect` rolls out: --checkpoint; none for expert demonstrations
    (alpha 1); else the bundled checkpoint, the navigator node's default, said on stderr.
    Raises ValueError when that is needed and this checkout has none."""
    if checkpoint is not None or alpha == 1.0:
        return checkpoint
    bundled = default_checkpoint_path()
    if not bundled.exists():
        raise ValueError(f"alpha {alpha:g} needs a policy: no --checkpoint given and no bundled "
                         f"checkpoint at {bundled}")
    print(f"dagger collect: no --checkpoint given: alpha {alpha:g} rolls out the bundled "
          f"checkpoint {bundled}", file=sys.stderr)
    return bundled


def recording(bag_dir: Path) -> bool:
    """A bag is still being written (dagger_expert works in <name>.partial/)."""
    return any(p.name.endswith(".partial") for p in bag_dir.iterdir())


def config_observation(config) -> dict:
    """The observation a policy config expects, for recording demonstrations before training."""
    return {"num_views": config.num_views, "height": config.rgb_hw[0], "width": config.rgb_hw[1],
            "max_depth": config.max_depth, "oracle_radius": config.waypoint_spacing}


def bag_size_mb(bag_dir: Path) -> float:
    files = [p for p in bag_dir.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 1e6


class RoundState:
    def __init__(self, path: Path):
        self.path = path
        self.data = json.loads(path.read_text()) if path.exists() else {"rounds": []}

    def save(self):
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=2))
        tmp.replace(self.path)


def train_round(bag_dirs, out: Path, init: Path | None, config: str, steps: int, seed: int,
                device: str, num_threads: int | None = None, lr: float = 1e-4) -> Path:
    from difnav_policy.training.train import train

    return Path(train(config=config, bag_dirs=[str(d) for d in bag_dirs], out=str(out),
                      init=str(init) if init else None, steps=steps, seed=seed, device=device,
                      num_threads=num_threads, lr=lr))


def run_rounds(args) -> Path:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state = RoundState(out / "state.json")
    state.data.setdefault("init", str(args.init))
    _, train_episodes = select_episodes(args.dataset, args.split, None, None)
    order = [e.episode_id for e in train_episodes]
    random.Random(args.seed).shuffle(order)
    bag_dirs = [Path(d) for d in args.bags]
    checkpoint = Path(args.init)
    done = {r["round"]: r for r in state.data["rounds"]}
    if 0 not in done and args.eval_per_category:
        summary = evaluate(checkpoint, args.dataset, args.eval_split, out / "round_0" / "eval",
                           per_category=args.eval_per_category, plots=2, seed=args.seed)
        state.data["rounds"].append({"round": 0, "alpha": None, "checkpoint": str(checkpoint),
                                     "eval": summary["all"]})
        state.save()
    for r in range(1, args.rounds + 1):
        round_dir = out / f"round_{r}"
        bag_dirs.append(round_dir / "bags")
        if r in done:
            checkpoint = Path(done[r]["checkpoint"])
            continue
        alpha = alpha_for_round(args.alpha, r - 1, args.alpha_decay)
        start = ((r - 1) * args.episodes) % max(len(order), 1)
        ids = [order[(start + i) % len(order)] for i in range(args.episodes)]
        if (round_dir / "bags").exists():  # an interrupted round: its bags are kept, redo the rest
            tqdm.write(f"round {r}: resuming, keeping {len(list((round_dir / 'bags').iterdir()))} bags")
        runs, failures, wall = collect(args.dataset, args.split, ids, round_dir / "bags", alpha,
                                       checkpoint, round_dir, seed=args.seed + r)
        new_checkpoint = train_round(bag_dirs, round_dir / "checkpoint.pt", checkpoint,
                                     args.config, args.steps, args.seed + r, args.device,
                                     args.num_threads, args.lr)
        entry = {"round": r, "alpha": alpha, "checkpoint": str(new_checkpoint),
                 "episodes": len(runs), "failures": failures,
                 "episodes_per_hour": 3600.0 * len(runs) / wall if wall else 0.0,
                 "bag_mb_per_episode": bag_size_mb(round_dir / "bags") / max(len(runs), 1),
                 "train_rollout": report.summarise(report.episode_rows(runs))["all"] if runs else {}}
        if args.eval_per_category:
            entry["eval"] = evaluate(new_checkpoint, args.dataset, args.eval_split,
                                     round_dir / "eval", per_category=args.eval_per_category,
                                     plots=2, seed=args.seed)["all"]
        state.data["rounds"].append(entry)
        state.save()
        checkpoint = new_checkpoint
    write_round_report(out, state.data["rounds"])
    return checkpoint


def write_round_report(out: Path, rounds) -> None:
    (out / "rounds.json").write_text(json.dumps(rounds, indent=2))
    lines = ["| round | alpha | SR | SPL | NE | episodes/h | bag MB/episode |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rounds:
        ev = r.get("eval", {})
        alpha = "BC" if r["alpha"] is None else f"{r['alpha']:.2f}"
        lines.append(f"| {r['round']} | {alpha} | "
                     f"{ev.get('SR', float('nan')):.1f} | {ev.get('SPL', float('nan')):.1f} | "
                     f"{ev.get('NE', float('nan')):.2f} | {r.get('episodes_per_hour', 0):.0f} | "
                     f"{r.get('bag_mb_per_episode', 0):.1f} |")
    (out / "rounds.md").write_text("\n".join(lines) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [r["round"] for r in rounds if "eval" in r]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for key in ("SR", "SPL"):
        ax.plot(xs, [r["eval"][key] for r in rounds if "eval" in r], marker="o", label=key)
    ax.set_xlabel("DAgger round (0 = BC)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "rounds.png", dpi=120)
    plt.close(fig)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="ros2 run difnav_policy dagger", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("--dataset", type=Path, default=None,
                       help="dataset directory (default: the procedural default dataset)")
        p.add_argument("--split", default="train")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", type=Path, required=True)

    c = sub.add_parser("collect", help="record episodes as bags (alpha 1, no checkpoint: demonstrations)")
    common(c)
    c.add_argument("--episodes", type=int, default=None, help="first N episodes of the split")
    c.add_argument("--alpha", type=float, default=1.0)
    c.add_argument("--checkpoint", type=Path, default=None,
                   help="policy to roll out (default: none with alpha 1, expert demonstrations; "
                        "the bundled checkpoint with alpha < 1)")
    c.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    c.add_argument("--config", default="cpu",
                   help="policy config (preset or JSON) whose observation (views, resolution, "
                        "waypoint spacing) the demonstrations are recorded with")

    for name in ("run", "pipeline"):
        r = sub.add_parser(name, help="DAgger rounds" if name == "run" else
                           "demonstrations -> BC -> DAgger rounds -> final fine-tune")
        common(r)
        r.add_argument("--rounds", type=int, default=5)
        r.add_argument("--episodes", type=int, default=20, help="episodes per round")
        r.add_argument("--alpha", type=float, default=0.10, help="expert probability (paper: 0.10)")
        r.add_argument("--alpha-decay", type=float, default=1.0,
                       help="alpha of round r = alpha * decay^r (1: constant, as the paper)")
        r.add_argument("--config", default="cpu")
        r.add_argument("--steps", type=int, default=2000, help="fine-tuning steps per round")
        r.add_argument("--device", default="cpu")
        r.add_argument("--eval-split", default="val_seen")
        r.add_argument("--eval-per-category", type=int, default=4,
                       help="held-out episodes per scene category evaluated after each round (0: none)")
        r.add_argument("--num-threads", type=int, default=None,
                       help="torch CPU threads for fine-tuning (1 is fastest on a busy machine)")
        r.add_argument("--lr", type=float, default=1e-4, help="peak learning rate of every training")
        if name == "run":
            r.add_argument("--init", type=Path, required=True, help="BC checkpoint")
            r.add_argument("--bags", nargs="*", default=[], help="earlier bags to aggregate")
        else:
            r.add_argument("--demo-episodes", type=int, default=200)
            r.add_argument("--bc-steps", type=int, default=6000)
            r.add_argument("--final-steps", type=int, default=3000)
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.command == "collect":
        try:
            args.checkpoint = collect_checkpoint(args.alpha, args.checkpoint)
        except ValueError as error:
            print(f"dagger collect: {error}", file=sys.stderr)
            return 2
    if args.dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        args.dataset = Path(ensure_default_dataset())
    if args.command == "collect":
        _, episodes = select_episodes(args.dataset, args.split, None, args.episodes)
        observation = None if args.checkpoint else config_observation(load_config(args.config))
        runs, failures, wall = collect(args.dataset, args.split, [e.episode_id for e in episodes],
                                       args.out, args.alpha, args.checkpoint, args.out.parent,
                                       seed=args.seed, observation=observation,
                                       storage=args.storage)
        print(f"{len(runs)} episodes recorded in {args.out} ({len(failures)} failed), "
              f"{3600 * len(runs) / max(wall, 1e-9):.0f} episodes/h, "
              f"{bag_size_mb(args.out) / max(len(runs), 1):.1f} MB per bag")
        return 0 if runs else 1
    if args.command == "run":
        final = run_rounds(args)
        print(f"last round checkpoint: {final}; table: {args.out}/rounds.md")
        return 0
    # pipeline
    out = args.out
    demos = out / "bags" / "expert"
    state = RoundState(out / "pipeline.json")
    if not state.data.get("demos_done"):
        _, episodes = select_episodes(args.dataset, args.split, None, args.demo_episodes)
        collect(args.dataset, args.split, [e.episode_id for e in episodes], demos, 1.0, None,
                out / "expert", seed=args.seed, observation=config_observation(load_config(args.config)))
        state.data["demos_done"] = True
        state.save()
    bc = out / "bc.pt"
    if not bc.exists():
        train_round([demos], bc, None, args.config, args.bc_steps, args.seed, args.device,
                    args.num_threads, args.lr)
    args.init, args.bags = bc, [str(demos)]
    args.out = out / "dagger"
    last = run_rounds(args)
    final = out / "final.pt"
    if not final.exists():
        round_bags = [demos] + [out / "dagger" / f"round_{r}" / "bags" for r in range(1, args.rounds + 1)]
        train_round(round_bags, final, last, args.config, args.final_steps, args.seed, args.device,
                    args.num_threads, args.lr)
    summary = evaluate(final, args.dataset, args.eval_split, out / "final_eval",
                       per_category=args.eval_per_category, seed=args.seed)
    print(report.markdown_table(summary))
    print(f"final checkpoint: {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
