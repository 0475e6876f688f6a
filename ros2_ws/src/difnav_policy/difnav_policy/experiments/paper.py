"""The paper's own protocol, from nothing: one model per scene category, BC on clean expert
demonstrations, DAgger rounds at alpha 0.10 (and the alpha ablation), a final fine-tune on the
aggregate, and the two tables of the paper (Table 1 and the DAgger ablation) beside ours.

    scripts/reproduce_paper.sh runs/paper                # everything, from nothing; resumes
    python -m difnav_policy.cli.paper run --out runs/paper --categories stairs   # one category
    python -m difnav_policy.cli.paper report --out runs/paper    # tables + PNG of a run so far
    make paper-table OUT=DIR                                     # the bundled paper checkpoints

`run` is a plan of steps (dataset, per category: demonstrations, BC, rounds, final fine-tune,
evaluations), each a subprocess of the project's own commands (make_dataset, in-process collect
and eval, train) with its log under <out>/logs/. A step is skipped when its output is complete,
so an interrupted run resumes where it stopped; an interrupted training resumes from its last
intermediate checkpoint. Rounds are collected in process (the simulator and navigator cores in
one process, the same semantics and bags as `dagger collect` through the ROS graph).
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import os
import random
import subprocess
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

CATEGORIES = ("open_area", "narrow_space", "stairs")
# The modules the steps run, in one place.
MAKE_DATASET = "difnav_sim.cli.make_dataset"
IN_PROCESS = "difnav_policy.cli.in_process"
TRAIN = "difnav_policy.cli.train"

# The paper's Table 1 (DifNav row; its SRL column is SPL) and its DAgger ablation table (CR:
# collisions per episode), against which every table here is printed.
PAPER_TABLE1 = {"open_area": {"NE": 2.2, "OSR": 90.5, "SR": 90.5, "SPL": 89.7},
                "narrow_space": {"NE": 1.5, "OSR": 93.3, "SR": 93.3, "SPL": 91.0},
                "stairs": {"NE": 1.5, "OSR": 100.0, "SR": 90.5, "SPL": 85.6}}
PAPER_DAGGER = {"BC": {"NE": 5.2, "OSR": 59.3, "SR": 21.0, "SPL": 15.9, "Coll.": 238.2},
                "0.10": {"NE": 2.2, "OSR": 87.6, "SR": 83.3, "SPL": 71.0, "Coll.": 14.0},
                "0.25": {"NE": 2.7, "OSR": 78.4, "SR": 76.2, "SPL": 75.4, "Coll.": 14.66},
                "0.50": {"NE": 2.5, "OSR": 81.9, "SR": 77.1, "SPL": 74.4, "Coll.": 17.12},
                "0.75": {"NE": 3.2, "OSR": 68.6, "SR": 63.8, "SPL": 61.0, "Coll.": 16.16}}


@dataclass(frozen=True)
class PaperProtocol:
    """The settings of the reproduction. Defaults are the bundled paper checkpoints' recipe.

    Args:
        seed: make_dataset's generator seed of the paper dataset (no other dataset of the
            project uses it). Default 30.
        train_routes: Train routes per scene, held-out ones included; each route has
            instructions_per_route instructions (the paper's scenes hold a few hundred
            instruction-trajectory pairs). Default 66.
        holdout_routes: Train routes per scene never trained on: the held-out part for every
            choice of the recipe (val_seen is measured, never tuned on). Default 6.
        val_routes: val_seen routes per scene: new start-goal pairs in the training scene.
            Default 16.
        instructions_per_route: Instructions per route. Default 3.
        config: Policy config file (JSON) of BC; relative paths are read from difnav_policy's
            config/ folder. Default "paper_cpu.json".
        bc_steps: Optimizer steps of BC. Default 400.
        rounds: DAgger rounds. Default 5 (the paper's).
        alpha: Expert probability of the main rounds (the paper's best, 0.10). Default 0.10.
        ablation_alphas: Further alphas, each its own rounds from the same BC model, on
            ablation_categories. Default (0.25, 0.50, 0.75).
        ablation_categories: Categories the ablation runs on. Default ("narrow_space",).
        round_episodes: Episodes collected per round (policy acts with probability 1 - alpha,
            the expert labels every state). Default 20.
        round_steps: Fine-tuning steps of each round, from the previous round's checkpoint, on
            the aggregate of the demonstrations and every round so far. Default 150.
        final_steps: Steps of the final fine-tune on the whole aggregate, same settings.
            Default 150.
        batch_size: Samples per step. Default 32.
        lr: Peak learning rate (AdamW, warmup then cosine). Default 3e-4.
        distance_loss_weight: lambda of L = L_diffusion + lambda L_dist. Default 1e-4 (the paper's).
        threads: torch threads of each step. Default 1 (the fastest on a busy 2-core machine).
        measure_holdout: Also measure BC and the final models on the held-out routes (for
            choosing recipe settings; the bundled recipe makes no choice, so off). Default False.
    """

    seed: int = 30
    train_routes: int = 66
    holdout_routes: int = 6
    val_routes: int = 16
    instructions_per_route: int = 3
    config: str = "paper_cpu.json"
    bc_steps: int = 400
    rounds: int = 5
    alpha: float = 0.10
    ablation_alphas: tuple[float, ...] = (0.25, 0.50, 0.75)
    ablation_categories: tuple[str, ...] = ("narrow_space",)
    round_episodes: int = 20
    round_steps: int = 150
    final_steps: int = 150
    batch_size: int = 32
    lr: float = 3e-4
    distance_loss_weight: float = 1e-4
    threads: int = 1
    measure_holdout: bool = False

    def validate(self) -> None:
        if self.holdout_routes >= self.train_routes:
            raise ValueError(f"holdout_routes ({self.holdout_routes}) must be fewer than train_routes "
                             f"({self.train_routes})")
        for name in ("bc_steps", "round_episodes", "round_steps", "final_steps", "batch_size", "val_routes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for a in (self.alpha, *self.ablation_alphas):
            if not 0.0 <= a <= 1.0:
                raise ValueError(f"alpha must be in [0, 1], got {a}")
        unknown = set(self.ablation_categories) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"unknown ablation categories {sorted(unknown)}; known: {CATEGORIES}")


def alpha_name(alpha: float) -> str:
    return f"{alpha:.2f}"


def config_path(name: str) -> Path:
    path = Path(name)
    if path.exists():
        return path
    from ..resources import package_share_file
    return package_share_file(f"config/{name}")


def make_dataset_args(protocol: PaperProtocol, out: Path) -> list[str]:
    """make_dataset's arguments for the paper dataset: one scene per category, new routes in the
    same scene for val_seen, no val_unseen scene."""
    return ["--out", str(out), "--scenes-per-category", "1", "--unseen-scenes-per-category", "0",
            "--episodes-per-scene", str(protocol.train_routes),
            "--val-episodes-per-scene", str(protocol.val_routes),
            "--instructions-per-route", str(protocol.instructions_per_route),
            "--seed", str(protocol.seed), "--no-progress"]


def split_episodes(dataset: Path, split: str) -> list[dict]:
    return json.load(gzip.open(dataset / "episodes" / split / f"{split}.json.gz"))["episodes"]


def episode_ids(dataset: Path, protocol: PaperProtocol) -> dict[str, dict[str, list[str]]]:
    """Per category: the BC / rounds ids (train), the held-out ids (whole routes of train, picked
    with the dataset seed) and the val_seen ids."""
    ids: dict[str, dict[str, list[str]]] = {}
    train = split_episodes(dataset, "train")
    val = split_episodes(dataset, "val_seen")
    for category in CATEGORIES:
        routes = defaultdict(list)
        for e in train:
            if e.get("scene_category") == category:
                routes[str(e["trajectory_id"])].append(str(e["episode_id"]))
        keys = sorted(routes)
        held = set(random.Random(protocol.seed).sample(keys, min(protocol.holdout_routes, len(keys) - 1)))
        val_routes = defaultdict(list)
        for e in val:
            if e.get("scene_category") == category:
                val_routes[str(e["trajectory_id"])].append(str(e["episode_id"]))
        ids[category] = {
            "train": [i for k in keys if k not in held for i in routes[k]],
            "holdout": [i for k in keys if k in held for i in routes[k]],
            "val_seen": [i for members in val_routes.values() for i in members],
            # every val_seen route once (its first instruction): the rounds' cheaper measurement
            "val_seen_routes": [members[0] for members in val_routes.values()]}
    return ids


class Runner:
    """Runs each step once: a step whose output is complete is skipped."""

    def __init__(self, out: Path, threads: int):
        self.out, self.threads = out, threads
        (out / "logs").mkdir(parents=True, exist_ok=True)

    def call(self, name: str, module: str, args: list[str]) -> None:
        log = self.out / "logs" / f"{name}.log"
        env = {**os.environ, "OMP_NUM_THREADS": str(self.threads)}
        with open(log, "a") as f:
            f.write(f"$ python -m {module} {' '.join(args)}\n")
            f.flush()
            code = subprocess.call([sys.executable, "-m", module, *args], stdout=f, stderr=subprocess.STDOUT,
                                   env=env)
        if code != 0:
            raise RuntimeError(f"step {name} failed (exit {code}); its log: {log}")

    def collect(self, name: str, dataset: Path, ids_file: Path, out: Path, alpha: float,
                checkpoint: Path | None, seed: int) -> None:
        if (out / "collect_summary.json").exists():
            return
        args = ["collect", "--dataset", str(dataset), "--split", "train", "--episode-ids", str(ids_file),
                "--alpha", str(alpha), "--seed", str(seed), "--resume", "--out", str(out)]
        if checkpoint is not None:
            args += ["--checkpoint", str(checkpoint)]
        self.call(name, IN_PROCESS, args)

    def train(self, name: str, out: Path, bags: list[Path], steps: int, protocol: PaperProtocol,
              init: Path | None) -> None:
        done = out.with_suffix(".done")
        if done.exists():
            return
        args = ["--bags", *map(str, bags), "--out", str(out), "--steps", str(steps),
                "--batch-size", str(protocol.batch_size), "--lr", str(protocol.lr),
                "--distance-loss-weight", str(protocol.distance_loss_weight),
                "--num-threads", str(protocol.threads), "--cache-dir", str(self.out / "feature_cache"),
                "--checkpoint-every", "100", "--no-progress"]
        args += ["--init", str(init)] if init is not None else ["--config", str(config_path(protocol.config))]
        if out.exists():
            args.append("--resume")
        self.call(name, TRAIN, args)
        done.write_text("complete\n")

    def evaluate(self, name: str, dataset: Path, split: str, ids_file: Path, checkpoint: Path, out: Path) -> dict:
        if not (out / "summary.json").exists():
            self.call(name, IN_PROCESS, ["eval", "--dataset", str(dataset), "--split", split,
                                         "--episode-ids", str(ids_file), "--checkpoint", str(checkpoint),
                                         "--seed", "0", "--plots", "2", "--out", str(out)])
        return json.loads((out / "summary.json").read_text())["summary"]["all"]


def plan(out: Path, protocol: PaperProtocol, categories: tuple[str, ...], only_alphas: tuple[float, ...] = (),
         runner: "Runner | None" = None):
    """The steps of the run in order, as (description, callable) pairs; only_alphas: the rounds
    of these alphas only (after BC), e.g. the ablation in a second process beside the main one."""
    runner = runner or Runner(out, protocol.threads)
    dataset = out / "dataset"
    steps = []

    def make_data():
        if not (dataset / "dataset.json").exists():
            runner.call("dataset", MAKE_DATASET, make_dataset_args(protocol, dataset))
        ids_dir = out / "ids"
        ids_dir.mkdir(exist_ok=True)
        for category, parts in episode_ids(dataset, protocol).items():
            for part, members in parts.items():
                (ids_dir / f"{category}_{part}.txt").write_text("\n".join(members) + "\n")
    steps.append(("dataset", make_data))

    def ids(category, part):
        return out / "ids" / f"{category}_{part}.txt"

    for category in categories:
        c = out / category
        expert, bc = c / "expert", c / "bc.pt"
        steps.append((f"{category}: expert demonstrations", lambda category=category, c=c, expert=expert:
                      runner.collect(f"{category}_expert", dataset, ids(category, "train"), expert, 1.0, None, 0)))
        steps.append((f"{category}: BC", lambda category=category, expert=expert, bc=bc:
                      runner.train(f"{category}_bc", bc, [expert], protocol.bc_steps, protocol, None)))
        for split in ("val_seen", "holdout") if protocol.measure_holdout else ("val_seen",):
            steps.append((f"{category}: BC on {split}", lambda category=category, c=c, bc=bc, split=split:
                          runner.evaluate(f"{category}_bc_{split}", dataset, "train" if split == "holdout" else split,
                                          ids(category, split), bc, c / "eval" / f"bc_{split}")))
        alphas = [protocol.alpha] + (list(protocol.ablation_alphas) if category in protocol.ablation_categories else [])
        if only_alphas:
            alphas = list(only_alphas)
        for alpha in alphas:
            a = c / f"alpha_{alpha_name(alpha)}"
            for r in range(1, protocol.rounds + 1):
                steps.append((f"{category}: alpha {alpha_name(alpha)} round {r}",
                              lambda category=category, c=c, a=a, r=r, alpha=alpha, expert=expert, bc=bc:
                              dagger_round(runner, dataset, protocol, category, ids(category, "train"),
                                           expert, bc, a, r, alpha)))
            steps.append((f"{category}: alpha {alpha_name(alpha)} final fine-tune",
                          lambda category=category, a=a, expert=expert:
                          runner.train(f"{category}_{a.name}_final", a / "final.pt",
                                       [expert] + [a / f"round_{r}" / "bags" for r in range(1, protocol.rounds + 1)],
                                       protocol.final_steps, protocol, a / f"round_{protocol.rounds}" / "checkpoint.pt")))
            for split in ("val_seen", "holdout") if protocol.measure_holdout else ("val_seen",):
                steps.append((f"{category}: alpha {alpha_name(alpha)} final on {split}",
                              lambda category=category, a=a, split=split:
                              runner.evaluate(f"{category}_{a.name}_final_{split}", dataset,
                                              "train" if split == "holdout" else split, ids(category, split),
                                              a / "final.pt", a / "eval" / f"final_{split}")))
            if alpha != protocol.alpha:
                continue  # the ablation's alphas: the final model only, as the paper's table
            for r in range(1, protocol.rounds + 1):
                steps.append((f"{category}: alpha {alpha_name(alpha)} round {r} on val_seen",
                              lambda category=category, a=a, r=r: measure_round(runner, dataset, category, a, r)))
    return steps


def dagger_round(runner: Runner, dataset: Path, protocol: PaperProtocol, category: str, train_ids: Path,
                 expert: Path, bc: Path, rounds_dir: Path, r: int, alpha: float) -> None:
    """Round r: roll out the previous checkpoint with expert probability alpha on the next
    round_episodes training episodes (every state labelled by the expert), aggregate, fine-tune
    from the previous checkpoint. Its measurement (measure_round) comes after the final model's,
    so that the run reaches the final model first."""
    previous = bc if r == 1 else rounds_dir / f"round_{r - 1}" / "checkpoint.pt"
    d = rounds_dir / f"round_{r}"
    d.mkdir(parents=True, exist_ok=True)
    members = [line for line in train_ids.read_text().split() if line]
    random.Random(protocol.seed + 1).shuffle(members)
    n = protocol.round_episodes
    chosen = [members[(i + (r - 1) * n) % len(members)] for i in range(n)]
    (d / "episode_ids.txt").write_text("\n".join(chosen) + "\n")
    name = f"{category}_{rounds_dir.name}_round_{r}"
    runner.collect(f"{name}_collect", dataset, d / "episode_ids.txt", d / "bags", alpha, previous, 100 + r)
    runner.train(f"{name}_train", d / "checkpoint.pt", [expert] + [rounds_dir / f"round_{k}" / "bags"
                                                                  for k in range(1, r + 1)],
                 protocol.round_steps, protocol, previous)


def measure_round(runner: Runner, dataset: Path, category: str, rounds_dir: Path, r: int) -> None:
    """Round r's checkpoint on every val_seen route once (BC and the final model are measured on
    the whole val_seen)."""
    d = rounds_dir / f"round_{r}"
    runner.evaluate(f"{category}_{rounds_dir.name}_round_{r}_val_seen", dataset, "val_seen",
                    runner.out / "ids" / f"{category}_val_seen_routes.txt", d / "checkpoint.pt", d / "eval_val_seen")


METRICS = ("SR", "OSR", "SPL", "NE", "Coll.")


def _summary(path: Path) -> dict | None:
    file = path / "summary.json"
    return json.loads(file.read_text())["summary"]["all"] if file.exists() else None


def collect_results(out: Path, protocol: PaperProtocol) -> list[dict]:
    """One row per (category, alpha, stage) with a val_seen measurement."""
    rows = []

    def add(category, alpha, stage, summary, holdout=None):
        if summary is None:
            return
        row = {"category": category, "alpha": alpha, "stage": stage, "episodes": summary["episodes"],
               "routes": summary["routes"], "SR_low": summary["SR_low"], "SR_high": summary["SR_high"]}
        row.update({m: summary[m] for m in METRICS})
        row["holdout_SR"] = holdout["SR"] if holdout else ""
        rows.append(row)

    for category in CATEGORIES:
        c = out / category
        add(category, "", "BC", _summary(c / "eval" / "bc_val_seen"), _summary(c / "eval" / "bc_holdout"))
        for alpha in (protocol.alpha, *protocol.ablation_alphas):
            a = c / f"alpha_{alpha_name(alpha)}"
            for r in range(1, protocol.rounds + 1):
                add(category, alpha_name(alpha), f"round {r}", _summary(a / f"round_{r}" / "eval_val_seen"))
            add(category, alpha_name(alpha), "final", _summary(a / "eval" / "final_val_seen"),
                _summary(a / "eval" / "final_holdout"))
    return rows


def _interval(row: dict) -> str:
    return f"{row['SR']:.1f} [{row['SR_low']:.0f}, {row['SR_high']:.0f}]"


def write_report(out: Path, protocol: PaperProtocol) -> str:
    """results.csv, results.md (Table 1 and the DAgger table beside the paper's) and
    sr_per_round.png; returns the Markdown."""
    rows = collect_results(out, protocol)
    if rows:
        with open(out / "results.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    main_alpha = alpha_name(protocol.alpha)
    lines = ["## Table 1: one model per scene, val_seen (new routes in the training scene)", "",
             "| category | ours: SR [95 %] | OSR | SPL | NE | Coll. | routes | paper SR | paper OSR | paper SPL | paper NE |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for category in CATEGORIES:
        final = [r for r in rows if r["category"] == category and r["alpha"] == main_alpha and r["stage"] == "final"]
        p = PAPER_TABLE1[category]
        if final:
            r = final[0]
            lines.append(f"| {category} | {_interval(r)} | {r['OSR']:.1f} | {r['SPL']:.1f} | {r['NE']:.2f} | "
                         f"{r['Coll.']:.2f} | {r['routes']} | {p['SR']} | {p['OSR']} | {p['SPL']} | {p['NE']} |")
        else:
            lines.append(f"| {category} | not run yet | | | | | | {p['SR']} | {p['OSR']} | {p['SPL']} | {p['NE']} |")
    lines += ["", "## The DAgger table: BC, every round and the final fine-tune, val_seen", "",
              "BC and final: the whole val_seen (every instruction of every route); the main "
              "alpha's rounds: each val_seen route once.", "",
              "| category | alpha | stage | SR [95 %] | OSR | SPL | NE | Coll. | held-out SR | paper SR | paper Coll. |",
              "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        paper = PAPER_DAGGER.get("BC" if r["stage"] == "BC" else r["alpha"]) if r["stage"] in ("BC", "final") else None
        ps = f"{paper['SR']} | {paper['Coll.']}" if paper else " | "
        held = f"{r['holdout_SR']:.1f}" if r["holdout_SR"] != "" else ""
        lines.append(f"| {r['category']} | {r['alpha']} | {r['stage']} | {_interval(r)} | {r['OSR']:.1f} | "
                     f"{r['SPL']:.1f} | {r['NE']:.2f} | {r['Coll.']:.2f} | {held} | {ps} |")
    settings = ", ".join(f"{k}={v}" for k, v in dataclasses.asdict(protocol).items())
    lines += ["", f"Settings: {settings}.", "The paper's DAgger rows are its one table over all categories."]
    text = "\n".join(lines) + "\n"
    (out / "results.md").write_text(text)
    plot_rounds(rows, protocol, out / "sr_per_round.png")
    return text


def plot_rounds(rows: list[dict], protocol: PaperProtocol, png: Path) -> None:
    if not rows:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = ["BC"] + [f"round {r}" for r in range(1, protocol.rounds + 1)] + ["final"]
    fig, axes = plt.subplots(1, len(CATEGORIES), figsize=(5 * len(CATEGORIES), 4), sharey=True)
    for ax, category in zip(axes, CATEGORIES):
        bc = [r for r in rows if r["category"] == category and r["stage"] == "BC"]
        for alpha in (protocol.alpha, *protocol.ablation_alphas):
            mine = {r["stage"]: r for r in rows if r["category"] == category and r["alpha"] == alpha_name(alpha)}
            series = bc + [mine[s] for s in stages[1:] if s in mine]
            if not series or (len(series) == 1 and alpha != protocol.alpha):
                continue  # BC alone is drawn once, with the main alpha
            xs = [stages.index(r["stage"]) for r in series]
            ax.errorbar(xs, [r["SR"] for r in series],
                        yerr=[[r["SR"] - r["SR_low"] for r in series], [r["SR_high"] - r["SR"] for r in series]],
                        marker="o", capsize=3, label=f"ours, alpha {alpha_name(alpha)}")
        ax.axhline(PAPER_TABLE1[category]["SR"], color="k", ls="--", lw=1, label="paper, Table 1")
        ax.axhline(PAPER_DAGGER["BC"]["SR"], color="gray", ls=":", lw=1, label="paper, BC (ablation)")
        ax.set_xticks(range(len(stages)), stages, rotation=45)
        ax.set_title(category)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("val_seen SR (95 % Wilson)")
    handles = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.legend(list(handles.values()), list(handles), fontsize=8, loc="lower center", ncol=len(handles))
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(png, dpi=110)
    plt.close(fig)


def run(out: Path, protocol: PaperProtocol, categories: tuple[str, ...], only_alphas: tuple[float, ...] = (),
        prepare_only: bool = False) -> int:
    """The plan's steps in order, skipping what is complete, the report rewritten after each;
    prepare_only: the dataset and the episode-id lists only."""
    from tqdm import tqdm

    protocol.validate()
    out.mkdir(parents=True, exist_ok=True)
    (out / "protocol.json").write_text(json.dumps(dataclasses.asdict(protocol), indent=1))
    steps = plan(out, protocol, categories, only_alphas)
    if prepare_only:
        steps[0][1]()
        return 0
    with tqdm(steps, desc="paper protocol", unit="step") as bar:
        for description, step in bar:
            bar.set_postfix_str(description)
            step()
            write_report(out, protocol)
    print(write_report(out, protocol))
    return 0


def table(out: Path, protocol: PaperProtocol, checkpoints: Path, runner: Runner | None = None) -> int:
    """`make paper-table`: the paper dataset from its seed, and each bundled per-category
    checkpoint (checkpoints/<category>.pt) on its own scene's whole val_seen, measured afresh;
    writes DIR/episodes.csv (evaluate's columns) and DIR/table.md, and prints the table beside
    the paper's. A category without a checkpoint is listed as such; none at all is an error."""
    from tqdm import tqdm

    present = [c for c in CATEGORIES if (checkpoints / f"{c}.pt").exists()]
    if not present:
        print(f"paper-table: no per-category checkpoint (<category>.pt) in {checkpoints}; "
              f"train them with scripts/reproduce_paper.sh", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    # One process per checkpoint, side by side, one thread each: the in-process loop is mostly
    # serial, so three of them share 2 cores better than one after the other with 2 threads.
    runner = runner or Runner(out, threads=1)
    dataset = out / "dataset"
    if not (dataset / "dataset.json").exists():
        runner.call("dataset", MAKE_DATASET, make_dataset_args(protocol, dataset))
    ids = episode_ids(dataset, protocol)

    def measure(category):
        ids_file = out / f"{category}_val_seen.txt"
        ids_file.write_text("\n".join(ids[category]["val_seen"]) + "\n")
        (out / category / "summary.json").unlink(missing_ok=True)
        return runner.evaluate(category, dataset, "val_seen", ids_file,
                               checkpoints / f"{category}.pt", out / category)

    with ThreadPoolExecutor(max_workers=len(present)) as pool:
        futures = {category: pool.submit(measure, category) for category in present}
        for future in tqdm(as_completed(futures.values()), total=len(futures), desc="paper table",
                           unit="checkpoint"):
            future.result()
    summaries = {category: future.result() for category, future in futures.items()}
    rows = []
    for category in present:
        with open(out / category / "episodes.csv", newline="") as f:
            rows += list(csv.DictReader(f))
    with open(out / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| category | SR [95 %] | OSR | SPL | NE | Coll. | episodes | paper SR | paper OSR | paper SPL | paper NE |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for category in CATEGORIES:
        p = PAPER_TABLE1[category]
        s = summaries.get(category)
        ours = (f"{_interval(s)} | {s['OSR']:.1f} | {s['SPL']:.1f} | {s['NE']:.2f} | {s['Coll.']:.2f} | "
                f"{s['episodes']}") if s else "no checkpoint | | | | | "
        lines.append(f"| {category} | {ours} | {p['SR']} | {p['OSR']} | {p['SPL']} | {p['NE']} |")
    text = "\n".join(lines) + "\n"
    (out / "table.md").write_text(text)
    print(text)
    return 0
