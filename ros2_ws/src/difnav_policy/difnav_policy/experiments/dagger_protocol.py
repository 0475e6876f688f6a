"""`ros2 run difnav_policy dagger`: the paper's training protocol, end to end.

    collect   episodes with the simulator, (navigator,) and dagger_expert as separate processes,
              one bag per episode; alpha 1 without a checkpoint records expert demonstrations,
              alpha < 1 without one rolls out the bundled checkpoint (as the navigator would)
    run       DAgger rounds from an initial (BC) checkpoint: each round collects E episodes with
              the current policy and expert probability alpha, aggregates every bag so far,
              fine-tunes from the previous checkpoint and evaluates on a held-out split
    pipeline  expert demonstrations -> BC -> DAgger rounds -> final fine-tune on the aggregate

Round state lives in <out>/state.json: an interrupted run resumes where it stopped. Per-round
metrics go to <out>/rounds.json, rounds.md and rounds.png. The rounds' settings are one
DaggerConfig; its fine-tuning settings are a TrainConfig, with `train`'s training flags but
--epochs and --val-every (--seed also seeds the collection).

A round itself (collect, aggregate, fine-tune) is dagger.rounds.run_round; this module adds the
evaluations through the graph (evaluation.evaluate), the resume state, the report and the CLI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import random
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from difnav_policy.dagger.collect import bag_size_mb, collect, collect_checkpoint
from difnav_policy.dagger.mixing import alpha_for_round
from difnav_policy.dagger.rounds import (ROUND_TRAIN_DEFAULTS, ROUND_TRAIN_FIELDS, RoundState,
                                         round_episode_ids, run_round, train_round)
from difnav_policy.episodes import select_episodes
from difnav_policy.evaluation import report
from difnav_policy.evaluation.evaluate import evaluate
from difnav_policy.graph.params import config_observation
from difnav_policy.training.config import TrainConfig, add_train_arguments, train_config_from_args
from difnav_policy.model.config import load_config


@dataclass(frozen=True)
class DaggerConfig:
    """The settings of DAgger rounds (`dagger run`; also `dagger pipeline`'s rounds and the
    ablations' DAgger variants).

    Args:
        init: The BC checkpoint round 1 rolls out and fine-tunes from; round r then starts from
            round r-1's checkpoint.
        out: Directory of the rounds: round_<r>/{bags, checkpoint.pt, eval, logs}, state.json
            (resume), rounds.json, rounds.md, rounds.png.
        dataset: Dataset directory. Default None: the procedural default dataset (made on first
            use).
        bags: Earlier bag directories (e.g. the expert demonstrations of BC) that every round's
            fine-tune aggregates with the rounds' own bags. Default: none.
        split: Dataset split whose episodes the rounds collect. Default "train".
        rounds: Number of rounds (0: the init checkpoint, possibly evaluated). Default 5.
        episodes: Episodes collected per round: the split's episodes shuffled once with seed,
            taken in turn across rounds. Default 20.
        alpha: Expert probability of round 1, in [0, 1] (the paper: 0.10). Default 0.10.
        alpha_decay: Round r's expert probability is alpha * alpha_decay^(r-1); 1 (default): a
            constant alpha, as the paper (VLN-CE decays it, 0.75).
        eval_split: Held-out split evaluated after every round. Default "val_seen".
        eval_per_category: Held-out episodes per scene category evaluated with the BC checkpoint
            (round 0) and after every round, through the ROS graph; 0: no evaluation. Default 4.
        seed: Seed of the episode order; round r collects and fine-tunes with seed + r, and
            every evaluation uses seed. Default 0.
        train: Fine-tuning settings of every round (steps per round, lr, device, ...). Its seed
            is not used (see seed). Default ROUND_TRAIN_DEFAULTS: 2000 steps, TrainConfig's
            defaults otherwise.
    """

    init: Path
    out: Path
    dataset: Path | None = None
    bags: tuple[str, ...] = ()
    split: str = "train"
    rounds: int = 5
    episodes: int = 20
    alpha: float = 0.10
    alpha_decay: float = 1.0
    eval_split: str = "val_seen"
    eval_per_category: int = 4
    seed: int = 0
    train: TrainConfig = ROUND_TRAIN_DEFAULTS

    def __post_init__(self) -> None:
        object.__setattr__(self, "init", Path(self.init))
        object.__setattr__(self, "out", Path(self.out))
        if self.dataset is not None:
            object.__setattr__(self, "dataset", Path(self.dataset))
        object.__setattr__(self, "bags", tuple(str(b) for b in self.bags))

    def validate(self) -> "DaggerConfig":
        """Raises ValueError naming the first wrong setting; returns self."""
        for name, minimum in (("rounds", 0), ("episodes", 1), ("eval_per_category", 0),
                              ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be within [0, 1], got {self.alpha}")
        if self.alpha_decay < 0:
            raise ValueError(f"alpha_decay must be >= 0, got {self.alpha_decay}")
        last = alpha_for_round(self.alpha, max(self.rounds - 1, 0), self.alpha_decay)
        if last > 1.0:
            raise ValueError(f"alpha {self.alpha} x alpha_decay {self.alpha_decay}^"
                             f"{self.rounds - 1} = {last:.3g} in round {self.rounds}: an expert "
                             "probability above 1")
        if not isinstance(self.train, TrainConfig):
            raise ValueError(f"train must be a TrainConfig, got {type(self.train).__name__}")
        self.train.validate()
        return self

    def round_train(self, round_index: int) -> TrainConfig:
        """The fine-tuning settings of round round_index (1-based): train with seed + round."""
        return self.train.replace(seed=self.seed + round_index)


def rounds_config_from_args(args: argparse.Namespace, **changes: Any) -> DaggerConfig:
    """The validated DaggerConfig of `dagger run/pipeline` arguments (those the namespace has;
    `changes` for the others, e.g. pipeline's init and bags)."""
    train = train_config_from_args(args, ROUND_TRAIN_DEFAULTS)
    names = [f.name for f in dataclasses.fields(DaggerConfig) if f.name != "train"]
    values = {name: getattr(args, name) for name in names if hasattr(args, name)}
    return DaggerConfig(**{**values, "train": train, **changes}).validate()


def run_rounds(config: DaggerConfig) -> Path:
    """The DAgger rounds of config (validated here); returns the last round's checkpoint. An
    interrupted run resumes from <out>/state.json: finished rounds are skipped."""
    config.validate()
    dataset = config.dataset
    if dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        dataset = Path(ensure_default_dataset())
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    state = RoundState(out / "state.json")
    state.data.setdefault("init", str(config.init))
    _, train_episodes = select_episodes(dataset, config.split, None, None)
    order = [e.episode_id for e in train_episodes]
    random.Random(config.seed).shuffle(order)
    bag_dirs = [Path(d) for d in config.bags]
    checkpoint = config.init
    done = {r["round"]: r for r in state.data["rounds"]}
    if 0 not in done and config.eval_per_category:
        summary = evaluate(checkpoint, dataset, config.eval_split, out / "round_0" / "eval",
                           per_category=config.eval_per_category, plots=2, seed=config.seed)
        state.data["rounds"].append({"round": 0, "alpha": None, "checkpoint": str(checkpoint),
                                     "eval": summary["all"]})
        state.save()
    for r in range(1, config.rounds + 1):
        round_dir = out / f"round_{r}"
        if r in done:
            checkpoint = Path(done[r]["checkpoint"])
            bag_dirs.append(round_dir / "bags")
            continue
        alpha = alpha_for_round(config.alpha, r - 1, config.alpha_decay)
        outcome = run_round(dataset, config.split, round_episode_ids(order, r, config.episodes),
                            round_dir, alpha, checkpoint, bag_dirs, config.round_train(r),
                            seed=config.seed + r)
        bag_dirs.append(round_dir / "bags")
        runs, wall = outcome.runs, outcome.wall_time_s
        entry = {"round": r, "alpha": alpha, "checkpoint": str(outcome.checkpoint),
                 "episodes": len(runs), "failures": outcome.failures,
                 "episodes_per_hour": 3600.0 * len(runs) / wall if wall else 0.0,
                 "bag_mb_per_episode": outcome.bag_mb_per_episode,
                 "train_rollout": report.summarise(report.episode_rows(runs))["all"] if runs else {}}
        if config.eval_per_category:
            entry["eval"] = evaluate(outcome.checkpoint, dataset, config.eval_split,
                                     round_dir / "eval", per_category=config.eval_per_category,
                                     plots=2, seed=config.seed)["all"]
        state.data["rounds"].append(entry)
        state.save()
        checkpoint = outcome.checkpoint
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
        r.add_argument("--config", default="cpu",
                       help="policy config of BC and of the demonstrations' observation (pipeline; "
                            "`run` fine-tunes --init, whose config is kept)")
        r.add_argument("--eval-split", default="val_seen")
        r.add_argument("--eval-per-category", type=int, default=4,
                       help="held-out episodes per scene category evaluated after each round (0: none)")
        add_train_arguments(r, ROUND_TRAIN_DEFAULTS, fields=ROUND_TRAIN_FIELDS, help_texts={
            "steps": "fine-tuning steps per round (default %(default)s)",
            "lr": "peak learning rate of every training (default %(default)s)",
            "num_threads": "torch CPU threads for training (1 is fastest on a busy machine)"})
        if name == "run":
            r.add_argument("--init", type=Path, required=True, help="BC checkpoint")
            r.add_argument("--bags", nargs="*", default=[], help="earlier bags to aggregate")
        else:
            r.add_argument("--demo-episodes", type=int, default=200)
            r.add_argument("--bc-steps", type=int, default=6000)
            r.add_argument("--final-steps", type=int, default=3000)
    args = parser.parse_args(argv)
    if args.command in ("run", "pipeline"):
        try:
            rounds_config_from_args(args, **pipeline_rounds(args))
            for name in ("bc_steps", "final_steps"):
                if getattr(args, name, 1) < 1:
                    raise ValueError(f"argument --{name.replace('_', '-')}: must be >= 1, "
                                     f"got {getattr(args, name)}")
        except ValueError as error:
            parser.error(str(error))
    return args


def pipeline_rounds(args: argparse.Namespace) -> dict[str, Any]:
    """The DaggerConfig fields `dagger pipeline` sets itself: its rounds start from its BC model
    (<out>/bc.pt), aggregate its demonstrations and live in <out>/dagger."""
    if args.command != "pipeline":
        return {}
    return {"init": args.out / "bc.pt", "bags": (str(args.out / "bags" / "expert"),),
            "out": args.out / "dagger"}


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
        final = run_rounds(rounds_config_from_args(args))
        print(f"last round checkpoint: {final}; table: {args.out}/rounds.md")
        return 0
    # pipeline
    rounds = rounds_config_from_args(args, **pipeline_rounds(args))
    out = args.out
    demos = out / "bags" / "expert"
    state = RoundState(out / "pipeline.json")
    if not state.data.get("demos_done"):
        _, episodes = select_episodes(args.dataset, args.split, None, args.demo_episodes)
        collect(args.dataset, args.split, [e.episode_id for e in episodes], demos, 1.0, None,
                out / "expert", seed=args.seed, observation=config_observation(load_config(args.config)))
        state.data["demos_done"] = True
        state.save()
    bc = rounds.init
    if not bc.exists():
        train_round([demos], bc, None, args.config, rounds.train.replace(steps=args.bc_steps))
    last = run_rounds(rounds)
    final = out / "final.pt"
    if not final.exists():
        round_bags = [demos] + [rounds.out / f"round_{r}" / "bags"
                                for r in range(1, rounds.rounds + 1)]
        train_round(round_bags, final, last, args.config,
                    rounds.train.replace(steps=args.final_steps))
    summary = evaluate(final, args.dataset, args.eval_split, out / "final_eval",
                       per_category=args.eval_per_category, seed=args.seed)
    print(report.markdown_table(summary))
    print(f"final checkpoint: {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
