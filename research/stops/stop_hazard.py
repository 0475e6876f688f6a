"""A stop learned over the decision sequence (not in the paper): a hazard model trained for the
first passage, not for single decisions.

H3 and H4 (research/recipes/recipe_stop_many_rollouts.sh) showed that a stop head which
separates near from far better per decision stops worse:
the episode ends at the first firing, so what counts is the first decision where the rule fires,
not how many decisions it classifies right. This module fits that directly. A small network
gives each decision t a hazard h_t, the probability of stopping there given the agent has not
stopped before. Under it the episode stops at t with probability h_t * prod_{s<t} (1 - h_s),
and the expected success is the sum of those probabilities over the decisions that stand
within the success radius, plus the chance of never stopping times "the run ended inside". The
loss is minus that expectation, averaged over whole never-stop rollouts. At test time the rule
stops at the first decision with h_t > threshold.

Inputs of decision t (causal: only decisions <= t): for every source checkpoint its stop score
and goal-head distance now, one and two decisions before, and their running minimum; the
decision index and the path walked (the episode-progress scales). Sources are checkpoints whose
signals were computed on the same states (stop_signals on bags, or never-stop traces of runs
with identical motion).

`python -m research.stops.stop_hazard --train A.json,B.json --eval A0.json,B0.json
A1.json,B1.json --out DIR` fits on the --train rollouts (one comma-separated group: one file
per source), picks the threshold on them, and replays the rule on every --eval group (each one
run, e.g. one sampler seed, with the same sources in the same order), next to each source's own
rule. Choose on a held-out part of train, never on val_seen.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from difnav_policy.evaluation.report import wilson_interval
from difnav_policy.history import GOAL_SCALE_M, episode_progress

from .stop_rules import StopRule, ending, load_traces
from .stop_rules import replay as replay_rule

LAGS = (0, 1, 2)  # a signal now and this many decisions before
OWN_RULE = StopRule("own", 0.5)  # the checkpoint's own stop decision


@dataclass
class HazardConfig:
    hidden: int = 32  # width of the one hidden layer (0: logistic regression on the inputs)
    steps: int = 1500  # full-batch Adam steps over every rollout
    lr: float = 3e-3  # Adam's learning rate
    weight_decay: float = 1e-4  # Adam's L2 penalty
    seed: int = 0  # initial weights, and the route folds of cross_fitted


def source_features(decisions: list[dict]) -> np.ndarray:
    """[T, F] causal inputs from one source checkpoint's signals on one episode."""
    columns = []
    for key, scale in (("stop_score", 1.0), ("goal_distance_m", GOAL_SCALE_M)):
        v = np.array([float(d.get(key, math.nan)) for d in decisions], dtype=np.float64) / scale
        if not np.isfinite(v).any():
            continue  # this checkpoint has no such head; every episode of it lacks it alike
        v = np.where(np.isfinite(v), v, 1.0)
        for lag in LAGS:
            columns.append(np.concatenate([np.repeat(v[:1], lag), v[:len(v) - lag]]) if lag else v)
        columns.append(np.minimum.accumulate(v))
    return np.stack(columns, axis=1) if columns else np.zeros((len(decisions), 0))


def episode_features(sources: Sequence[dict]) -> np.ndarray:
    """[T, F] inputs of one episode seen by every source (the same episode and decisions)."""
    decisions = sources[0]["decisions"]
    for other in sources[1:]:
        if len(other["decisions"]) != len(decisions) or any(
                abs(float(a["distance_to_goal_m"]) - float(b["distance_to_goal_m"])) > 1e-3
                for a, b in zip(decisions, other["decisions"])):
            raise ValueError(f"episode {sources[0]['episode_id']}: the sources' decisions differ (not "
                             "the same motion); hazard inputs need signals on the same states")
    progress = np.array([episode_progress(int(d["step"]), float(d["path_distance_m"])) for d in decisions])
    return np.concatenate([*(source_features(s["decisions"]) for s in sources), progress], axis=1)


def aligned(runs: Sequence[list[dict]]) -> list[list[dict]]:
    """Per episode id present in every source: [episode of source 0, of source 1, ...]."""
    by_id = [{e["episode_id"]: e for e in run} for run in runs]
    ids = [i for i in by_id[0] if all(i in other for other in by_id[1:])]
    if not ids:
        raise ValueError("the sources share no episode id")
    return [[source[i] for source in by_id] for i in ids]


class HazardStop(nn.Module):
    def __init__(self, inputs: int, config: HazardConfig):
        super().__init__()
        self.config = config
        self.register_buffer("mean", torch.zeros(inputs))
        self.register_buffer("std", torch.ones(inputs))
        self.net = nn.Linear(inputs, 1) if config.hidden == 0 else nn.Sequential(
            nn.Linear(inputs, config.hidden), nn.ReLU(), nn.Linear(config.hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Hazard logits [..., T] from inputs [..., T, F]."""
        return self.net((x - self.mean) / self.std).squeeze(-1)


def padded(episodes: Sequence[Sequence[dict]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Inputs [E, T, F], mask [E, T], inside [E, T] and ended_inside [E] of aligned episodes."""
    feats = [episode_features(e) for e in episodes]
    length = max(len(f) for f in feats)
    x = torch.zeros(len(feats), length, feats[0].shape[1])
    mask = torch.zeros(len(feats), length, dtype=torch.bool)
    inside = torch.zeros(len(feats), length)
    ended = torch.zeros(len(feats))
    for i, (f, sources) in enumerate(zip(feats, episodes)):
        e = sources[0]
        x[i, :len(f)] = torch.from_numpy(f).float()
        mask[i, :len(f)] = True
        radius = float(e["success_radius_m"])
        inside[i, :len(f)] = torch.tensor([float(d["distance_to_goal_m"]) <= radius for d in e["decisions"]])
        ended[i] = float(float(e["final_distance_m"]) <= radius)
    return x, mask, inside, ended


def expected_success(logits: torch.Tensor, mask: torch.Tensor, inside: torch.Tensor,
                     ended: torch.Tensor) -> torch.Tensor:
    """[E] probability of success when the episode stops at t with h_t prod_{s<t}(1 - h_s)."""
    log_h = torch.nn.functional.logsigmoid(logits).masked_fill(~mask, -math.inf)
    log_not = torch.nn.functional.logsigmoid(-logits).masked_fill(~mask, 0.0)
    survived = torch.cumsum(log_not, dim=1) - log_not  # log prod_{s<t} (1 - h_s)
    stop_at = torch.exp(log_h + survived)
    never = torch.exp(log_not.sum(dim=1))
    return (stop_at * inside).sum(dim=1) + never * ended


def fit(episodes: Sequence[Sequence[dict]], config: HazardConfig | None = None,
        progress: bool = True) -> HazardStop:
    config = config or HazardConfig()
    x, mask, inside, ended = padded(episodes)
    torch.manual_seed(config.seed)
    model = HazardStop(x.shape[-1], config)
    valid = x[mask]
    model.mean.copy_(valid.mean(dim=0))
    model.std.copy_(valid.std(dim=0).clamp_min(1e-3))
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    for _ in tqdm(range(config.steps), desc="hazard fit", disable=not progress):
        optimizer.zero_grad()
        loss = -expected_success(model(x), mask, inside, ended).mean()
        loss.backward()
        optimizer.step()
    return model.eval()


@torch.no_grad()
def hazards(model: HazardStop, episodes: Sequence[Sequence[dict]]) -> list[np.ndarray]:
    return [torch.sigmoid(model(torch.from_numpy(episode_features(e)).float())).numpy() for e in episodes]


def replay(episodes: Sequence[Sequence[dict]], h: Sequence[np.ndarray], threshold: float) -> list[bool]:
    """Success of each episode when it stops at the first decision with hazard > threshold."""
    out = []
    for sources, hazard in zip(episodes, h):
        fired = np.flatnonzero(hazard > threshold)
        final, _ = ending(sources[0], int(fired[0]) if len(fired) else None)
        out.append(final <= float(sources[0]["success_radius_m"]))
    return out


def own_rule(episodes: Sequence[Sequence[dict]], source: int) -> list[bool]:
    """Success of each episode under source `source`'s own stop decisions."""
    return [replay_rule(sources[source], OWN_RULE)["success"] for sources in episodes]


THRESHOLDS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


def choose_threshold(episodes, h) -> tuple[float, dict[float, float]]:
    srs = {t: 100.0 * float(np.mean(replay(episodes, h, t))) for t in THRESHOLDS}
    return max(srs, key=lambda t: (srs[t], -abs(t - 0.5))), srs


def cross_fitted(runs: Sequence[list[list[dict]]], folds: int, config: HazardConfig,
                 threshold: float) -> tuple[list[bool], list[bool]]:
    """Route-grouped K-fold on the eval runs themselves: every route's episodes (all runs, i.e.
    all sampler seeds) are judged by a hazard fitted on the other folds' routes, so the signals
    it learns from are as out-of-sample as the ones it is judged on. (hazard wins, source 0's
    own-rule wins) over every episode of every run."""
    episodes = [e for run in runs for e in run]
    routes = sorted({e[0]["trajectory_id"] for e in episodes})
    if folds < 2 or folds > len(routes):
        raise ValueError(f"cross-fitting needs 2 <= folds <= routes ({len(routes)}), got {folds}")
    order = np.random.default_rng(config.seed).permutation(len(routes))
    fold_of = {routes[j]: k % folds for k, j in enumerate(order)}
    wins, own = [], []
    for k in range(folds):
        train = [e for e in episodes if fold_of[e[0]["trajectory_id"]] != k]
        test = [e for e in episodes if fold_of[e[0]["trajectory_id"]] == k]
        model = fit(train, config, progress=False)
        wins += replay(test, hazards(model, test), threshold)
        own += own_rule(test, 0)
    return wins, own


def _group(spec: str) -> list[list[dict]]:
    return aligned([load_traces(Path(p)) for p in spec.split(",")])


def summary(name: str, wins: Sequence[bool]) -> str:
    n, k = len(wins), int(sum(wins))
    low, high = wilson_interval(k, n)
    return f"{name}: SR {100.0 * k / max(n, 1):.1f} [{100 * low:.0f}, {100 * high:.0f}] ({k}/{n})"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m research.stops.stop_hazard",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", required=True, help="comma-separated traces, one per source")
    parser.add_argument("--cross-fit", type=int, default=0, metavar="K",
                        help="also fit and judge on the eval runs by route-grouped K-fold")
    parser.add_argument("--eval", nargs="*", default=[], help="groups like --train, one per run")
    parser.add_argument("--hidden", type=int, default=HazardConfig.hidden)
    parser.add_argument("--steps", type=int, default=HazardConfig.steps)
    parser.add_argument("--seed", type=int, default=HazardConfig.seed)
    parser.add_argument("--out", type=Path, default=None, help="write hazard.pt and hazard.md here")
    args = parser.parse_args(argv)
    if args.hidden < 0 or args.steps < 1:
        parser.error("--hidden must be >= 0 and --steps >= 1")
    try:
        train = _group(args.train)
        evals = [_group(spec) for spec in args.eval]
    except ValueError as error:
        parser.error(str(error))
    config = HazardConfig(hidden=args.hidden, steps=args.steps, seed=args.seed)
    model = fit(train, config)
    threshold, sweep = choose_threshold(train, hazards(model, train))
    lines = [f"Fitted on {len(train)} rollouts ({len({e[0]['trajectory_id'] for e in train})} routes), "
             f"{config}.",
             "Threshold on the training rollouts: " + ", ".join(f"{t:g} {v:.1f}" for t, v in sweep.items())
             + f" -> {threshold:g}",
             summary("training rollouts, each source's own rule (source 0)", own_rule(train, 0))]
    pooled: dict[str, list[bool]] = {}
    for k, run in enumerate(evals):
        h = hazards(model, run)
        rows = {f"hazard > {threshold:g}": replay(run, h, threshold)}
        rows.update({f"hazard > {t:g} (swept here)": replay(run, h, t) for t in THRESHOLDS if t != threshold})
        rows.update({f"source {s}'s own rule": own_rule(run, s) for s in range(len(run[0]))})
        lines.append(f"\neval run {k} ({len(run)} episodes):")
        for name, wins in rows.items():
            lines.append("  " + summary(name, wins))
            pooled.setdefault(name, []).extend(wins)
    if len(evals) > 1:
        lines.append("\npooled over the eval runs:")
        lines.extend("  " + summary(name, wins) for name, wins in pooled.items())
    if args.cross_fit and evals:
        try:
            for t in (0.3, 0.5, 0.7):
                wins, own = cross_fitted(evals, args.cross_fit, config, t)
                lines.append(f"\ncross-fitted on the eval runs ({args.cross_fit} route folds), hazard > {t:g}:")
                lines.extend(["  " + summary("hazard", wins), "  " + summary("source 0's own rule", own)])
        except ValueError as error:
            parser.error(str(error))
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        torch.save({"state_dict": model.state_dict(), "config": asdict(config), "threshold": threshold,
                    "inputs": int(model.mean.shape[0])}, args.out / "hazard.pt")
        (args.out / "hazard.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
