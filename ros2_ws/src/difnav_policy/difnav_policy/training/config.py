"""The training settings of the DifNav policy: one dataclass (TrainConfig) and one declaration of
its command-line flags, shared by `train`, `dagger run/pipeline` and `ablations`.

TrainConfig holds how a policy is trained (length, optimizer, data options, device, logging); what
it is trained on and where it goes (the policy config, bag directories, output checkpoint, --init,
--resume, held-out bags) are arguments of train(), since a DAgger study trains many checkpoints
with one TrainConfig.

    parser = argparse.ArgumentParser()
    add_train_arguments(parser, TrainConfig(steps=2000))     # the CLI's defaults
    settings = train_config_from_args(parser.parse_args())   # validated TrainConfig
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
import os
from dataclasses import dataclass
from typing import Any, Iterable, Mapping


# DifNavPolicy's top-level modules, the units TrainConfig.train_only can train alone.
FEATURE_DTYPES = ("float32", "float16")
TRAINABLE_MODULES = ("state_encoder", "action_head", "distance_head", "goal_head", "stop_encoder")


class TrainConfigError(ValueError):
    """An invalid TrainConfig field (None: the epochs/steps pair)."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class TrainConfig:
    """How the policy is trained. Steps are optimizer steps (one batch each, on every process
    under torchrun); an epoch is one pass over the training samples.

    Args:
        epochs: Training length in epochs (passes over the samples). Exactly one of epochs and
            steps; with --resume, the total to reach, not the number still to run. Default None.
        steps: Training length in optimizer steps; exactly one of epochs and steps. With
            --resume the total to reach. Default None (the CLIs: train requires one of
            --epochs/--steps; `dagger` defaults to 2000 per round, `ablations` to 6000).
        batch_size: Samples per optimizer step and process (with torchrun the global batch is
            batch_size x WORLD_SIZE). Larger batches smooth the gradient and cost memory and
            time per step. Default 32.
        lr: Peak learning rate of AdamW, reached after the warmup and decayed to 0 by a cosine
            schedule at the last step. Must be > 0. Default 1e-4.
        weight_decay: AdamW's decoupled weight decay (per step, times lr); >= 0. Default 1e-6.
        warmup_steps: Steps of linear warmup from 0 to lr. Default None: min(500, 10% of the
            total steps).
        distance_loss_weight: lambda of L = L_diffusion + lambda L_dist. Default None: the
            policy config's (the paper's 1e-4); given, it replaces the config's, also when
            fine-tuning with init (the checkpoint records the value used).
        spacing: Rescale every expert waypoint offset longer than 1 cm to this length [m] before
            training (the action stats are fitted to the rescaled offsets). Default None: the
            offsets as recorded.
        hard_decision_weight: How much more often a "hard" decision is drawn than the others:
            the first decision of an episode and turns (the expert's waypoint leaves the direction
            of travel by more than 30 deg; data.samples.decision_kinds). They are about
            12 % of the samples, and there the instruction, not the history, tells the way.
            > 0; default 1.0: uniform sampling (each epoch a permutation); otherwise samples
            are drawn with replacement by weight, an "epoch" still being len(samples) samples.
        freeze_depth_cnn: Keep the depth CNN's weights (from init or resume) fixed, as the paper
            keeps its pre-trained depth encoder frozen. Every cached depth view is then encoded
            once before the first step instead of in every step (the depth CNN is about a third
            of a CPU training step). The checkpoint is unchanged in form: the agent still runs
            the CNN on each panorama. Needs init or resume (a frozen random CNN is useless), the
            depth encoder "cnn" and the packed batches (one process, num_workers 0). Default
            False.
        feature_dtype: The dtype in which the training samples' frozen features (RGB view
            features, depth images, or their frozen-CNN encodings) are held in memory:
            "float32" (default) or "float16", which halves the tables held through the training
            at a rounding of about 5e-4 relative (R1's training, 21,600 samples: 1.36 -> 0.68 GB;
            peak RSS while loading 4.09 -> 3.54 GB, as each bag is read in float32 first; 119k
            samples in float32 took 22 of the machine's 24 GB). Batches are cast back to
            float32, so the model computes as before. Held-out bags stay float32.
        train_only: Train only these top-level modules of the policy (DifNavPolicy's
            state_encoder, action_head, distance_head, goal_head, stop_encoder) and keep every
            other weight of init or resume fixed, in eval mode (no dropout). For fine-tuning the
            stop on new states without moving the rest: e.g. ("stop_encoder", "distance_head")
            re-fits it on the policy's own rollouts while the motion, and so every trajectory
            for a given sampler seed, stays exactly as it was. Needs init or resume. Default
            None: train everything.
        seed: Seed of torch and numpy (rank r of torchrun uses seed + r) and of the sample
            order; >= 0. Same seed, data and settings: the same run on the same device. Default 0.
        device: Torch device, e.g. "cpu", "cuda", "cuda:1". Default None: "cuda" when available,
            else "cpu" (under torchrun each rank takes cuda:LOCAL_RANK).
        num_threads: torch CPU threads (torch.set_num_threads). 1 is much faster than several
            on a machine whose cores are busy with other work. Default None: torch's default.
        num_workers: DataLoader worker processes. 0 (default) gathers batches in the training
            process from packed feature tables, the fastest on one device.
        cache_dir: Directory of the frozen-feature cache (features of every bag, computed once).
            Default None: $DIFNAV_FEATURE_CACHE, else ~/.cache/difnav/features.
        checkpoint_every: Steps between intermediate checkpoints (written atomically to the
            output, with the state --resume needs); 0: only the final one. Default 1000.
        log_every: Steps between the loss entries of the training log (the first and last steps
            are always logged); >= 1. Default 10.
        val_every: Steps between measurements on the held-out bags (train's val_bags), if any;
            0: only at the end. Default 250.
        progress: Show a tqdm progress bar (rank 0 only). Default True.
    """

    epochs: int | None = None
    steps: int | None = None
    batch_size: int = 32
    lr: float = 1e-4
    weight_decay: float = 1e-6
    warmup_steps: int | None = None
    distance_loss_weight: float | None = None
    spacing: float | None = None
    hard_decision_weight: float = 1.0
    freeze_depth_cnn: bool = False
    feature_dtype: str = "float32"
    train_only: tuple[str, ...] | None = None
    seed: int = 0
    device: str | None = None
    num_threads: int | None = None
    num_workers: int = 0
    cache_dir: str | None = None
    checkpoint_every: int = 1000
    log_every: int = 10
    val_every: int = 250
    progress: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.cache_dir, os.PathLike):  # a Path is kept as its string: JSON-able
            object.__setattr__(self, "cache_dir", os.fspath(self.cache_dir))
        if isinstance(self.train_only, list):  # from JSON or argparse's nargs
            object.__setattr__(self, "train_only", tuple(self.train_only))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> "TrainConfig":
        """A copy with these fields changed; an unknown name is a TypeError that names it."""
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise TypeError(f"unknown TrainConfig field(s) {unknown}; known: {list(self.field_names())}")
        return dataclasses.replace(self, **changes)

    def validate(self) -> "TrainConfig":
        """Raises TrainConfigError (a ValueError) naming the first wrong field; returns self."""
        if (self.epochs is None) == (self.steps is None):
            raise TrainConfigError("give exactly one of epochs or steps, got "
                                   f"epochs={self.epochs}, steps={self.steps}")
        _integer(self, "epochs", 1, optional=True)
        _integer(self, "steps", 1, optional=True)
        _integer(self, "batch_size", 1)
        _real(self, "lr", positive=True)
        _real(self, "weight_decay")
        _integer(self, "warmup_steps", 0, optional=True)
        _real(self, "distance_loss_weight", optional=True)
        _real(self, "spacing", positive=True, optional=True, unit=" m")
        _real(self, "hard_decision_weight", positive=True)
        if not isinstance(self.freeze_depth_cnn, bool):
            raise TrainConfigError(f"freeze_depth_cnn must be True or False, got "
                                   f"{self.freeze_depth_cnn!r}", "freeze_depth_cnn")
        if self.feature_dtype not in FEATURE_DTYPES:
            raise TrainConfigError(f"feature_dtype must be one of {list(FEATURE_DTYPES)}, got "
                                   f"{self.feature_dtype!r}", "feature_dtype")
        if self.train_only is not None:
            modules = self.train_only
            if (not isinstance(modules, tuple) or not modules
                    or any(m not in TRAINABLE_MODULES for m in modules)):
                raise TrainConfigError(f"train_only must name one or more of {list(TRAINABLE_MODULES)}, "
                                       f"got {modules!r}", "train_only")
        _integer(self, "seed", 0)
        if self.device is not None:
            import torch

            try:
                torch.device(self.device)
            except (RuntimeError, TypeError, ValueError) as error:
                raise TrainConfigError(f"device must be a torch device such as 'cpu' or 'cuda', "
                                       f"got {self.device!r}", "device") from error
        _integer(self, "num_threads", 1, optional=True)
        _integer(self, "num_workers", 0)
        if self.cache_dir is not None and not isinstance(self.cache_dir, str):
            raise TrainConfigError(f"cache_dir must be a path, got {self.cache_dir!r}", "cache_dir")
        _integer(self, "checkpoint_every", 0)
        _integer(self, "log_every", 1)
        _integer(self, "val_every", 0)
        if not isinstance(self.progress, bool):
            raise TrainConfigError(f"progress must be True or False, got {self.progress!r}",
                                   "progress")
        return self

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        """The config of to_dict's output; missing keys take the defaults, unknown ones are an
        error. Not validated: call validate()."""
        unknown = sorted(set(data) - set(cls.field_names()))
        if unknown:
            raise ValueError(f"unknown TrainConfig keys: {unknown}")
        return cls(**data)


def _integer(config: TrainConfig, name: str, minimum: int, optional: bool = False) -> None:
    value = getattr(config, name)
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise TrainConfigError(f"{name} must be an integer >= {minimum}, got {value!r}", name)


def _real(config: TrainConfig, name: str, positive: bool = False, optional: bool = False,
          unit: str = "") -> None:
    value = getattr(config, name)
    if value is None and optional:
        return
    ok = (not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value)
          and (value > 0 if positive else value >= 0))
    if not ok:
        raise TrainConfigError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}"
                               f"{unit}, got {value!r}", name)


# ----------------------------------------------------------------------------------------------
# Command line: every TrainConfig field is one flag, declared here only.

# field -> (argparse keywords, help). "%(default)s" shows the CLI's own default.
_FLAGS: dict[str, tuple[dict[str, Any], str]] = {
    "epochs": ({"type": int}, "training length in passes over the samples (or --steps)"),
    "steps": ({"type": int}, "training length in optimizer steps (or --epochs); with --resume the "
                             "total to reach"),
    "batch_size": ({"type": int}, "samples per optimizer step (default %(default)s)"),
    "lr": ({"type": float}, "peak learning rate: linear warmup, then cosine decay to 0 "
                            "(default %(default)s)"),
    "weight_decay": ({"type": float}, "AdamW weight decay (default %(default)s)"),
    "warmup_steps": ({"type": int}, "linear warmup steps (default min(500, 10%% of the steps))"),
    "distance_loss_weight": ({"type": float}, "lambda of L = L_diffusion + lambda L_dist (default: "
                                              "the config's, the paper's 1e-4); also when "
                                              "fine-tuning with --init"),
    "spacing": ({"type": float}, "rescale expert offsets to this length [m] (default: as recorded)"),
    "hard_decision_weight": ({"type": float}, "draw first decisions and turns this many times more "
                                              "often than straight-on ones (default %(default)s)"),
    "freeze_depth_cnn": ({"action": "store_true"}, "keep the depth CNN of --init/--resume fixed and "
                                                   "encode the cached depth views once"),
    "feature_dtype": ({"choices": FEATURE_DTYPES}, "dtype of the frozen feature tables in memory; "
                                                   "float16 halves them (default %(default)s)"),
    "train_only": ({"nargs": "+", "choices": TRAINABLE_MODULES, "metavar": "MODULE"},
                   "train only these modules of --init/--resume (state_encoder, action_head, "
                   "distance_head, goal_head, stop_encoder); the rest stays fixed"),
    "seed": ({"type": int}, "seed of the weights' init, the sample order and the noise "
                            "(default %(default)s)"),
    "device": ({}, "cpu | cuda | cuda:N (default: cuda when available, else cpu)"),
    "num_threads": ({"type": int}, "torch CPU threads (1 is fastest on a busy machine; default: "
                                   "torch's)"),
    "num_workers": ({"type": int}, "DataLoader worker processes (default %(default)s: batches from "
                                   "packed features in the training process)"),
    "cache_dir": ({}, "frozen feature cache (default $DIFNAV_FEATURE_CACHE or "
                      "~/.cache/difnav/features)"),
    "checkpoint_every": ({"type": int}, "steps between intermediate checkpoints (0: only the last; "
                                        "default %(default)s)"),
    "log_every": ({"type": int}, "steps between training-log entries (default %(default)s)"),
    "val_every": ({"type": int}, "steps between held-out measurements (default %(default)s)"),
    "progress": ({"action": "store_false"}, "no progress bar"),
}
assert tuple(_FLAGS) == TrainConfig.field_names()


def flag(name: str) -> str:
    """The command-line flag of a TrainConfig field: --batch-size; --no-progress for progress."""
    return "--no-progress" if name == "progress" else "--" + name.replace("_", "-")


def add_train_arguments(parser: argparse.ArgumentParser,
                        defaults: TrainConfig | Mapping[str, Any] | None = None, *,
                        fields: Iterable[str] | None = None,
                        help_texts: Mapping[str, str] | None = None) -> tuple[str, ...]:
    """Declare the flags of these TrainConfig fields (default: all) on parser, each defaulting to
    `defaults` (a TrainConfig or a mapping of fields over TrainConfig's defaults). help_texts
    replaces a field's help text. With both epochs and steps, neither with a default, they are
    a required mutually exclusive pair (train's --epochs | --steps). Returns the declared
    fields; train_config_from_args reads them back. A field left out keeps its default unless
    the CLI declares an argument of that name itself (as `dagger` does with --seed)."""
    base = _as_config(defaults)
    names = TrainConfig.field_names() if fields is None else tuple(fields)
    unknown = sorted(set(names) - set(TrainConfig.field_names()))
    if unknown:
        raise ValueError(f"unknown TrainConfig field(s) {unknown}")
    help_texts = dict(help_texts or {})
    exclusive = "epochs" in names and "steps" in names
    if exclusive and (base.epochs is not None or base.steps is not None):
        raise ValueError("a CLI with both --epochs and --steps cannot default either")
    group = parser.add_mutually_exclusive_group(required=True) if exclusive else None
    for name in TrainConfig.field_names():
        if name not in names:
            continue
        keywords, text = _FLAGS[name]
        target = group if group is not None and name in ("epochs", "steps") else parser
        target.add_argument(flag(name), dest=name, default=getattr(base, name),
                            help=help_texts.pop(name, text), **keywords)
    if help_texts:
        raise ValueError(f"help for undeclared field(s) {sorted(help_texts)}")
    return names


def train_config_from_args(args: argparse.Namespace,
                           defaults: TrainConfig | Mapping[str, Any] | None = None,
                           **changes: Any) -> TrainConfig:
    """The validated TrainConfig of parsed arguments: every TrainConfig field the namespace has,
    over `defaults` for the others, then `changes`. Raises TrainConfigError naming the flag, e.g.
    "argument --lr: lr must be a finite number > 0, got 0.0"; a CLI passes it to parser.error."""
    values = {name: getattr(args, name) for name in TrainConfig.field_names() if hasattr(args, name)}
    config = _as_config(defaults).replace(**values).replace(**changes)
    try:
        return config.validate()
    except TrainConfigError as error:
        if error.field is None:
            raise TrainConfigError(f"{error} (--epochs/--steps)") from None
        raise TrainConfigError(f"argument {flag(error.field)}: {error}", error.field) from None


def _as_config(defaults: TrainConfig | Mapping[str, Any] | None) -> TrainConfig:
    if defaults is None:
        return TrainConfig()
    if isinstance(defaults, TrainConfig):
        return defaults
    return TrainConfig().replace(**dict(defaults))
