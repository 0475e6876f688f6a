"""One DAgger round: collect episodes with the current policy and expert probability alpha,
aggregate them with every earlier bag, fine-tune the current checkpoint on the aggregate.

The multi-round protocol around it (evaluation after every round, resume, the report, the
pipeline demonstrations -> BC -> rounds -> final, the `dagger` command) is
experiments.dagger_protocol; this module evaluates nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from difnav_policy.dagger.collect import bag_size_mb, collect
from difnav_policy.training.config import TrainConfig

# Fine-tuning settings of `dagger run/pipeline` (and of ablations' DAgger rounds): TrainConfig's
# defaults, but a length, since a round is a short fine-tune from the previous checkpoint; the
# pipeline's BC and final trainings take --bc-steps and --final-steps instead.
ROUND_TRAIN_DEFAULTS = TrainConfig(steps=2000)
# Its flags: every TrainConfig field but epochs (a round's length is in steps), val_every (rounds
# have no held-out bags during training; they evaluate through the graph) and seed (declared by
# the subcommands themselves: it seeds the collection and the episode order too).
ROUND_TRAIN_FIELDS = tuple(f for f in TrainConfig.field_names()
                           if f not in ("epochs", "val_every", "seed"))


class RoundState:
    """JSON state of a resumable run (state.json): written atomically."""

    def __init__(self, path: Path):
        self.path = path
        self.data = json.loads(path.read_text()) if path.exists() else {"rounds": []}

    def save(self):
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=2))
        tmp.replace(self.path)


def train_round(bag_dirs, out: Path, init: Path | None, config, settings: TrainConfig) -> Path:
    """One training of the protocol (BC, a round's fine-tune, the final one) on every bag under
    bag_dirs: from init if given (config then ignored), else a fresh policy of config."""
    from difnav_policy.training.train import train

    return Path(train(config, [str(d) for d in bag_dirs], str(out), settings,
                      init=str(init) if init else None))


def round_episode_ids(order, round_index: int, episodes: int) -> list:
    """The episode ids round round_index (1-based) collects: the next `episodes` of order, taken
    in turn across rounds (wrapping around)."""
    start = ((round_index - 1) * episodes) % max(len(order), 1)
    return [order[(start + i) % len(order)] for i in range(episodes)]


@dataclass
class RoundOutcome:
    checkpoint: Path  # the fine-tuned checkpoint (round_dir/checkpoint.pt)
    runs: list = field(default_factory=list)  # graph.runner.EpisodeRun of every collected episode
    failures: list = field(default_factory=list)
    wall_time_s: float = 0.0  # of the collection
    bag_mb_per_episode: float = 0.0


def run_round(dataset: Path, split: str, episode_ids, round_dir: Path, alpha: float,
              checkpoint: Path, earlier_bags, settings: TrainConfig, seed: int) -> RoundOutcome:
    """Collects episode_ids into round_dir/bags (checkpoint rolling out, expert probability
    alpha, seed), then fine-tunes checkpoint on earlier_bags plus those bags into
    round_dir/checkpoint.pt with settings (the checkpoint's own config is kept)."""
    bags = round_dir / "bags"
    if bags.exists():  # an interrupted round: its bags are kept, redo the rest
        tqdm.write(f"{round_dir.name}: resuming, keeping {len(list(bags.iterdir()))} bags")
    runs, failures, wall = collect(dataset, split, episode_ids, bags, alpha, checkpoint,
                                   round_dir, seed=seed)
    # From the previous checkpoint: its config is used, so none is passed.
    new_checkpoint = train_round([*earlier_bags, bags], round_dir / "checkpoint.pt", checkpoint,
                                 None, settings)
    return RoundOutcome(new_checkpoint, runs, failures, wall,
                        bag_size_mb(bags) / max(len(runs), 1))
