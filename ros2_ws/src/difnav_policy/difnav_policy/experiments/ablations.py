"""`ros2 run difnav_policy ablations`: the paper's ablation study (history form, waypoint spacing,
stop form, DAgger alpha) plus the action-head baselines: regression (its multimodality claim)
and the CMA-style discrete low-level policy (FORWARD 0.25 m / TURN 15 degrees / STOP).

Every variant is the base config with one JSON of DifNavConfig overrides
(config/ablations/<family>-<variant>.json) on top, trained from the same expert demonstrations
for the same number of steps and evaluated on val_seen through the real ROS graph (evaluate()).
Demonstrations are recorded once per observation: the spacing variants need their own, recorded
with oracle radius = waypoint spacing. A DAgger variant is the BC model fine-tuned by R rounds of
`dagger run` (experiments.dagger_protocol.run_rounds) with its alpha; "none" is BC only.

Layout under --out:
  demos/<observation>/       expert bags (alpha 1), reused by every variant with that observation
  models/<digest>/           one trained model per distinct (config, data, steps, seed), so
                             variants that equal the base config share it; eval-<digest>/ inside
  dagger/alpha_<a>-<digest>/ the DAgger rounds of one alpha
  results/<family>/<variant>.json   written last: a variant with this file is skipped on rerun
  <family>.md, <family>.png, ablations.md
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

from tqdm import tqdm

from difnav_policy.dagger.collect import collect
from difnav_policy.dagger.rounds import train_round
from difnav_policy.data.bags import list_episode_bags, read_episode_bag
from difnav_policy.episodes import select_episodes
from difnav_policy.evaluation.evaluate import evaluate
from difnav_policy.experiments.dagger_protocol import DaggerConfig, run_rounds
from difnav_policy.graph.params import config_observation
from difnav_policy.model.config import DifNavConfig
from difnav_policy.resources import package_share_file
from difnav_policy.training.config import TrainConfig, add_train_arguments, train_config_from_args
from difnav_policy.model.config import load_config

# The paper's results (R2R-CE val_seen). Its tables head the SPL column "SRL"; the text defines
# SPL. Tables: history = "Comparison of different representation for history modeling"
# (table:Aba-his); spacing = "Comparison of different Waypoint Spacing in Demonstration
# Trajectories" (table:Aba-ws); stop = "Comparison of different stop strategy" (table:Aba-stop);
# dagger = "Evaluation of the effectiveness of DAgger training" (table:Aba-DAgger). The paper
# has no regression-head ablation; its diffusion row is the default configuration (3 latest,
# 0.5 m, normalised distance), the row shared by table:Aba-his, table:Aba-ws and table:Aba-stop.
PAPER = {
    "history": {"current_only": {"SR": 49.5, "SPL": 46.6}, "sparse_4": {"SR": 89.2, "SPL": 86.4},
                "latest_5": {"SR": 74.3, "SPL": 68.7}, "latest_3": {"SR": 91.4, "SPL": 88.8}},
    "spacing": {"0.25": {"SR": 71.4, "SPL": 68.8}, "0.5": {"SR": 91.4, "SPL": 88.8},
                "1.0": {"SR": 78.1, "SPL": 62.3}},
    "stop": {"distance": {"SR": 91.4, "SPL": 88.8}, "classification": {"SR": 80.0, "SPL": 77.6},
             "weighted_classification": {"SR": 17.5, "SPL": 17.5}},
    "head": {"diffusion": {"SR": 91.4, "SPL": 88.8}},
    "dagger": {"none": {"SR": 21.0, "SPL": 15.9}, "0.10": {"SR": 83.3, "SPL": 71.0},
               "0.25": {"SR": 76.2, "SPL": 75.4}, "0.50": {"SR": 77.1, "SPL": 74.4},
               "0.75": {"SR": 63.8, "SPL": 61.0}},
}

# Variants in the paper's row order. Config families read config/ablations/<family>-<variant>.json;
# the DAgger variants are expert probabilities (None: BC only) on the base config.
FAMILIES = {
    "history": ("current_only", "sparse_4", "latest_5", "latest_3"),
    "spacing": ("0.25", "0.5", "1.0"),
    "stop": ("distance", "classification", "weighted_classification"),
    "head": ("diffusion", "regression", "discrete"),
    "dagger": ("none", "0.10", "0.25", "0.50", "0.75"),
}
TITLES = {"history": "History form", "spacing": "Waypoint spacing [m]", "stop": "Stop form",
          "head": "Action head", "dagger": "DAgger alpha"}
TABLE_METRICS = ("SR", "SPL", "OSR", "NE", "nDTW")
# Training settings of every variant (BC and the DAgger rounds' fine-tunes): TrainConfig's
# defaults with a longer training than a DAgger round's. Only these fields are flags: a model's
# directory is the digest of (config, demonstrations, steps, seed, lr), and other settings
# would have to enter that digest to be varied without mixing models. --seed is the study's own
# flag (it seeds the demonstrations and the evaluations too).
ABLATION_TRAIN_DEFAULTS = TrainConfig(steps=6000)
ABLATION_TRAIN_FIELDS = ("steps", "lr", "device", "num_threads")
PAPER_METRICS = ("SR", "SPL")


def default_variants_dir() -> Path:
    """The package's config/ablations (resources.package_share_file)."""
    return package_share_file("config/ablations")


def default_base_config() -> Path:
    """The package's config/bundled.json (resources.package_share_file)."""
    return package_share_file("config/bundled.json")


def digest(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:12]


def dagger_alpha(variant: str) -> float | None:
    return None if variant == "none" else float(variant)


def variant_config(base: DifNavConfig, family: str, variant: str, variants_dir: Path) -> DifNavConfig:
    """The base config with the variant's overrides (DAgger variants: the base config)."""
    if family not in FAMILIES or variant not in FAMILIES[family]:
        raise ValueError(f"unknown ablation variant {family}/{variant}; known: {FAMILIES}")
    if family == "dagger":
        return DifNavConfig.from_dict(base.to_dict())
    path = variants_dir / f"{family}-{variant}.json"
    if not path.is_file():
        raise ValueError(f"ablation variant {family}/{variant} has no override file {path}")
    overrides = json.loads(path.read_text())
    if not isinstance(overrides, dict):
        raise ValueError(f"{path} must hold a JSON object of DifNavConfig fields")
    try:
        return DifNavConfig.from_dict({**base.to_dict(), **overrides})
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: {error}") from error


class Study:
    """The shared pieces of one ablation study: data, trained models and their evaluations, each
    made once and found again on disk when the study is rerun."""

    def __init__(self, args):
        self.args = args
        self.train = train_config_from_args(args, ABLATION_TRAIN_DEFAULTS)
        self.out = Path(args.out)
        self.base = load_config(args.base_config)
        self.dataset = Path(args.dataset)
        _, episodes = select_episodes(self.dataset, "train", None, args.demo_episodes)
        if not episodes:
            raise ValueError(f"dataset {self.dataset} has no train episodes")
        self.demo_ids = [e.episode_id for e in episodes]

    # -- data ----------------------------------------------------------------------------------
    def demos(self, config: DifNavConfig) -> Path:
        """Expert bags recorded with this config's observation (oracle radius = its spacing)."""
        observation = config_observation(config)
        name = (f"radius{observation['oracle_radius']:g}-{observation['height']}x"
                f"{observation['width']}-{observation['num_views']}views-"
                f"{digest([observation, str(self.dataset), self.demo_ids])}")
        root = self.out / "demos" / name
        bags, done = root / "bags", root / "done.json"
        if done.exists():
            return bags
        recorded = set()
        if bags.exists():
            recorded = {read_episode_bag(b, images=False).episode_id for b in list_episode_bags(bags)}
        missing = [e for e in self.demo_ids if e not in recorded]
        failures = []
        if missing:
            tqdm.write(f"demonstrations {name}: recording {len(missing)} of {len(self.demo_ids)} episodes")
            _, failures, _ = collect(self.dataset, "train", missing, bags, 1.0, None, root,
                                     seed=self.args.seed, observation=observation,
                                     timeout=self.args.timeout)
        if not list_episode_bags(bags):
            raise RuntimeError(f"no expert demonstration was recorded in {bags}; see {root}/logs")
        done.write_text(json.dumps({"observation": observation, "episodes": self.demo_ids,
                                    "failures": failures}, indent=2))
        return bags

    # -- models --------------------------------------------------------------------------------
    def train_spec(self, config: DifNavConfig, demos: Path) -> dict:
        return {"config": config.to_dict(), "demos": demos.parent.name,
                "steps": self.train.steps, "seed": self.train.seed, "lr": self.train.lr}

    def bc_model(self, config: DifNavConfig, demos: Path) -> Path:
        model_dir = self.out / "models" / digest(self.train_spec(config, demos))
        checkpoint = model_dir / "checkpoint.pt"
        if not checkpoint.exists():
            model_dir.mkdir(parents=True, exist_ok=True)
            (model_dir / "spec.json").write_text(json.dumps(self.train_spec(config, demos), indent=2))
            train_round([demos], checkpoint, None, config, self.train)
        return checkpoint

    def dagger_model(self, config: DifNavConfig, demos: Path, alpha: float) -> Path:
        """BC, then R rounds of `dagger run` with expert probability alpha (constant, as the
        paper); run_rounds keeps its own state.json, so an interrupted alpha resumes."""
        bc = self.bc_model(config, demos)
        spec = {**self.train_spec(config, demos), "alpha": alpha, "rounds": self.args.rounds,
                "round_episodes": self.args.round_episodes, "round_steps": self.round_steps}
        out = self.out / "dagger" / f"alpha_{alpha:.2f}-{digest(spec)}"
        rounds = DaggerConfig(init=bc, out=out, dataset=self.dataset, bags=[str(demos)],
                              split="train", rounds=self.args.rounds,
                              episodes=self.args.round_episodes, alpha=alpha, alpha_decay=1.0,
                              eval_split=self.args.eval_split, eval_per_category=0,
                              seed=self.args.seed,
                              train=self.train.replace(steps=self.round_steps))
        return run_rounds(rounds)

    @property
    def round_steps(self) -> int:
        return self.args.round_steps or self.train.steps

    # -- evaluation ----------------------------------------------------------------------------
    def eval_spec(self) -> dict:
        return {"dataset": str(self.dataset), "split": self.args.eval_split,
                "per_category": self.args.eval_per_category, "max_steps": self.args.max_steps,
                "seed": self.args.seed}

    def evaluation(self, checkpoint: Path) -> dict:
        eval_dir = checkpoint.parent / f"eval-{digest(self.eval_spec())}"
        done = eval_dir / "summary.json"
        if done.exists():
            return json.loads(done.read_text())["summary"]
        return evaluate(checkpoint, self.dataset, self.args.eval_split, eval_dir,
                        per_category=self.args.eval_per_category, plots=self.args.plots,
                        seed=self.args.seed, max_steps=self.args.max_steps,
                        timeout=self.args.timeout)

    # -- one variant ---------------------------------------------------------------------------
    def variant_spec(self, family: str, variant: str, config: DifNavConfig) -> dict:
        spec = {"config": config.to_dict(), "demo_episodes": self.demo_ids, "steps": self.train.steps,
                "lr": self.train.lr, "eval": self.eval_spec()}
        if family == "dagger" and dagger_alpha(variant) is not None:
            spec["dagger"] = {"alpha": dagger_alpha(variant), "rounds": self.args.rounds,
                              "round_episodes": self.args.round_episodes,
                              "round_steps": self.round_steps}
        return spec

    def run_variant(self, family: str, variant: str, config: DifNavConfig) -> dict | None:
        path = result_path(self.out, family, variant)
        spec = self.variant_spec(family, variant, config)
        if path.exists():
            result = json.loads(path.read_text())
            # Config fields added since the result was written take their defaults; fields
            # removed since are mapped by the legacy-key shim (DifNavConfig.from_stored).
            result["spec"]["config"] = DifNavConfig.from_stored(result["spec"]["config"]).to_dict()
            if result["spec"] != spec:
                raise ValueError(f"{path} was made with other settings (config, data, steps or "
                                 "evaluation) than this run; use another --out or remove it")
            return result
        demos = self.demos(config)
        alpha = dagger_alpha(variant) if family == "dagger" else None
        checkpoint = self.bc_model(config, demos) if alpha is None else \
            self.dagger_model(config, demos, alpha)
        summary = self.evaluation(checkpoint)
        if "all" not in summary:
            tqdm.write(f"{family}/{variant}: no evaluation episode finished; see {checkpoint.parent}")
            return None
        result = {"family": family, "variant": variant, "spec": spec, "checkpoint": str(checkpoint),
                  "eval": summary, "paper": PAPER.get(family, {}).get(variant)}
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(result, indent=2))
        tmp.replace(path)
        return result


def result_path(out: Path, family: str, variant: str) -> Path:
    return out / "results" / family / f"{variant}.json"


# ----------------------------------------------------------------------------------------------
# Tables and charts


def cell(value, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def family_table(family: str, results: dict[str, dict | None]) -> str:
    header = ["variant", *TABLE_METRICS, *(f"paper {m}" for m in PAPER_METRICS)]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    for variant in FAMILIES[family]:
        result = results.get(variant)
        ours = result["eval"]["all"] if result else {}
        paper = PAPER.get(family, {}).get(variant) or {}
        values = [cell(ours.get(m), 2 if m == "NE" else 1) for m in TABLE_METRICS]
        values += [cell(paper.get(m), 1) for m in PAPER_METRICS]
        lines.append(f"| {variant} | " + " | ".join(values) + " |")
    return "\n".join(lines)


def family_chart(family: str, results: dict[str, dict | None], png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    variants = FAMILIES[family]
    x = np.arange(len(variants))
    bars = [("SR", "ours", "tab:blue", None), ("SPL", "ours", "tab:orange", None),
            ("SR", "paper", "tab:blue", "//"), ("SPL", "paper", "tab:orange", "//")]
    width = 0.8 / len(bars)
    fig, ax = plt.subplots(figsize=(3.0 + 1.4 * len(variants), 3.4))
    for i, (metric, source, colour, hatch) in enumerate(bars):
        heights = []
        for v in variants:
            if source == "ours":
                value = (results.get(v) or {}).get("eval", {}).get("all", {}).get(metric)
            else:
                value = (PAPER.get(family, {}).get(v) or {}).get(metric)
            heights.append(np.nan if value is None else value)
        ax.bar(x + (i - 1.5) * width, heights, width, color=colour, hatch=hatch,
               alpha=1.0 if source == "ours" else 0.35, edgecolor="black", linewidth=0.4,
               label=f"{metric} ({source})")
    ax.set_xticks(x, variants)
    ax.set_ylim(0, 100)
    ax.set_ylabel("%")
    ax.set_title(TITLES[family])
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def write_reports(out: Path, families, results: dict[str, dict[str, dict | None]], settings: str) -> None:
    sections = [f"# DifNav ablations\n\n{settings}\n"]
    for family in families:
        table = family_table(family, results[family])
        (out / f"{family}.md").write_text(f"## {TITLES[family]}\n\n{settings}\n\n{table}\n")
        family_chart(family, results[family], out / f"{family}.png")
        sections.append(f"## {TITLES[family]}\n\n{table}\n\n![{family}]({family}.png)\n")
    (out / "ablations.md").write_text("\n".join(sections))


# ----------------------------------------------------------------------------------------------
# Command line


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="ros2 run difnav_policy ablations", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, default=None,
                        help="dataset directory (default: the procedural default dataset)")
    parser.add_argument("--base-config", default=str(default_base_config()),
                        help="preset (cpu, paper) or JSON of DifNavConfig fields the variants "
                             "override (default: config/bundled.json)")
    parser.add_argument("--families", nargs="+", choices=tuple(FAMILIES), default=list(FAMILIES))
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--variants-dir", type=Path, default=default_variants_dir(),
                        help="directory of <family>-<variant>.json overrides")
    parser.add_argument("--demo-episodes", type=int, default=200,
                        help="expert demonstrations: the first N train episodes")
    parser.add_argument("--eval-split", default="val_seen")
    parser.add_argument("--eval-per-category", type=int, default=4,
                        help="evaluation episodes per scene category")
    parser.add_argument("--rounds", type=int, default=5, help="DAgger rounds")
    parser.add_argument("--round-episodes", type=int, default=20, help="episodes per DAgger round")
    parser.add_argument("--round-steps", type=int, default=None,
                        help="fine-tuning steps per DAgger round (default: --steps)")
    parser.add_argument("--max-steps", type=int, default=0,
                        help="decisions per evaluation episode before it ends (0: simulator "
                             "default; demonstrations and DAgger rollouts always use the default)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per episode")
    parser.add_argument("--plots", type=int, default=2, help="top-down PNGs per evaluation")
    parser.add_argument("--seed", type=int, default=0)
    add_train_arguments(parser, ABLATION_TRAIN_DEFAULTS, fields=ABLATION_TRAIN_FIELDS, help_texts={
        "steps": "training steps of every variant (default %(default)s)",
        "lr": "peak learning rate of every training (default %(default)s)",
        "num_threads": "torch CPU threads for training and for the simulator and navigator "
                       "processes (1 is fastest on a busy machine)"})
    args = parser.parse_args(argv)
    for name in ("demo_episodes", "eval_per_category", "rounds", "round_episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    try:
        train_config_from_args(args, ABLATION_TRAIN_DEFAULTS)
    except ValueError as error:
        parser.error(str(error))
    return args


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.dataset is None:
        from difnav_sim.tasks.dataset import ensure_default_dataset
        args.dataset = Path(ensure_default_dataset())
    if args.num_threads:
        # The simulator and navigator processes of every evaluation and rollout inherit this:
        # torch threads beyond the free cores stall them (seconds per decision on a busy machine).
        os.environ["OMP_NUM_THREADS"] = str(args.num_threads)
    families = list(dict.fromkeys(args.families))
    study = Study(args)
    # Every variant's config is checked before any recording or training starts.
    plan = [(f, v, variant_config(study.base, f, v, args.variants_dir))
            for f in families for v in FAMILIES[f]]
    args.out.mkdir(parents=True, exist_ok=True)
    settings = (f"{len(study.demo_ids)} expert demonstrations, {args.steps} training steps, "
                f"{args.eval_split} with {args.eval_per_category} episode(s) per scene category"
                + (f"; DAgger: {args.rounds} rounds x {args.round_episodes} episodes, "
                   f"{study.round_steps} steps each" if "dagger" in families else "")
                + f". Base config: {args.base_config}. SR, SPL, OSR, nDTW in %, NE in m; "
                "paper: R2R-CE val_seen.")
    results = {f: {} for f in families}
    with tqdm(plan, desc="ablations", unit="variant") as bar:
        for family, variant, config in bar:
            bar.set_postfix_str(f"{family}/{variant}")
            results[family][variant] = study.run_variant(family, variant, config)
            write_reports(args.out, families, results, settings)
    print((args.out / "ablations.md").read_text())
    missing = [f"{f}/{v}" for f in families for v in FAMILIES[f] if results[f].get(v) is None]
    if missing:
        print(f"no result for {', '.join(missing)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
