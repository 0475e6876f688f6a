"""Stop-rule replay: what SR a different stop rule would give, without re-running the episodes.

A stop ends the episode and nothing else: the motion up to a decision does not depend on the
stop rule. So one in-process run with stopping disabled and every decision traced
(`in_process eval --never-stop --trace`, or stop_signals on never-stop rollout bags) holds every
rule's episode: a rule stops at the first decision where it fires, and the episode ends where
the agent stood then. A rule that never fires ends where the run ended (75 decisions).
Replaying the checkpoint's own rule gives the same episodes as a normal evaluation, decision for
decision.

Signals of a decision (the trace's keys): the distance head's stop score (normalised distance, or
1 - p for the classification stop modes), its metres, the auxiliary goal head's distance, and
"own": the checkpoint's own stop decision (0 where it fired), whatever its mode and threshold.
Rules (StopRule) compare one signal, or the mean of both heads' metres, with a threshold,
optionally for `consecutive` decisions in a row, and for a landmark goal head optionally with the
own stop as a fallback until the landmark is found (episode_stop.EpisodeStop, the agent's rule);
the sweep always holds the own rule. Choose a
rule on a held-out part of train, never on val_seen.

`python -m research.stops.stop_rules TRACES.json [MORE.json ...] [--out DIR]
[--dataset DIR --split SPLIT]` prints the
sweep (SR with its 95 % Wilson interval and routes per rule; several files: sampler seeds of the
same episodes, pooled, with each run's SR) and each head's calibration (r with the true distance,
median prediction near and far), and writes stop_rules.md and a PNG of both heads' predictions
against the true distance. --dataset adds the own and the best rule's SR and ceiling per kind
of stop clause (an object, a doorway, a room: the generator's landmark of each goal).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

from difnav_policy.evaluation.report import wilson_interval

from ..extension.episode_stop import EpisodeStop

SIGNALS = ("score", "distance_head_m", "goal_head_m", "mean_m", "own")


@dataclass(frozen=True)
class StopRule:
    """Stop when `signal` < threshold at `consecutive` decisions in a row; with `fallback`, also
    where the checkpoint's own stop fires while the goal head's distance has not yet been below
    seen_m (episode_stop.EpisodeStop, the rule the agent runs with goal_stop_fallback)."""

    signal: str
    threshold: float
    consecutive: int = 1
    fallback: bool = False
    seen_m: float = 9.0

    def __post_init__(self):
        if self.signal not in SIGNALS:
            raise ValueError(f"signal must be one of {SIGNALS}, got {self.signal!r}")
        if self.consecutive < 1:
            raise ValueError(f"consecutive must be >= 1, got {self.consecutive}")

    @property
    def name(self) -> str:
        run = f" x{self.consecutive}" if self.consecutive > 1 else ""
        if self.signal == "own":
            return f"own rule (the checkpoint's){run}"
        unit = "" if self.signal == "score" else " m"
        fallback = f", else own until goal_head_m < {self.seen_m:g} m" if self.fallback else ""
        return f"{self.signal} < {self.threshold:g}{unit}{run}{fallback}"


def signal_values(decisions: list[dict], signal: str) -> np.ndarray:
    """The signal at every decision (NaN where the checkpoint lacks it, which never fires)."""
    def value(d: dict) -> float:
        if signal == "score":
            return float(d["stop_score"])
        if signal == "distance_head_m":
            return float(d["predicted_distance_m"])
        if signal == "goal_head_m":
            return float(d["goal_distance_m"])
        if signal == "own":
            return math.nan if "policy_stop" not in d else 0.0 if d["policy_stop"] else 1.0
        return 0.5 * (float(d["predicted_distance_m"]) + float(d["goal_distance_m"]))
    return np.array([value(d) for d in decisions], dtype=np.float64)


def first_stop(decisions: list[dict], rule: StopRule) -> int | None:
    """Index of the decision where the rule stops the episode (None: it never fires)."""
    below = signal_values(decisions, rule.signal) < rule.threshold  # NaN compares False
    own = signal_values(decisions, "own") < 0.5 if rule.fallback else np.zeros(len(decisions), bool)
    goal = signal_values(decisions, "goal_head_m") if rule.fallback else np.full(len(decisions), np.nan)
    episode = EpisodeStop(rule.consecutive, rule.fallback, rule.seen_m)
    for i, fires in enumerate(below):
        if episode.update(bool(fires), bool(own[i]), float(goal[i])):
            return i
    return None


def ending(episode: dict, stop: int | None) -> tuple[float, int]:
    """(final distance [m], steps taken) when the episode stops at decision `stop`, or runs to
    its end (None)."""
    if stop is None:
        return float(episode["final_distance_m"]), len(episode["decisions"])
    return float(episode["decisions"][stop]["distance_to_goal_m"]), stop


def replay(episode: dict, rule: StopRule) -> dict:
    """The episode as the rule would have ended it: final distance, success, steps taken."""
    i = first_stop(episode["decisions"], rule)
    final, steps = ending(episode, i)
    return {"episode_id": episode["episode_id"], "trajectory_id": episode["trajectory_id"],
            "scene_category": episode["scene_category"], "stopped": i is not None,
            "final_distance_m": final, "success": final <= float(episode["success_radius_m"]),
            "steps": steps}


def evaluate_rule(episodes: list[dict], rule: StopRule) -> dict:
    rows = [replay(e, rule) for e in episodes]
    n, wins = len(rows), sum(r["success"] for r in rows)
    low, high = wilson_interval(wins, n)
    per_category = {}
    for category in sorted({r["scene_category"] for r in rows}):
        members = [r for r in rows if r["scene_category"] == category]
        per_category[category] = 100.0 * sum(r["success"] for r in members) / len(members)
    return {"rule": rule.name, "SR": 100.0 * wins / max(n, 1), "SR_low": 100.0 * low,
            "SR_high": 100.0 * high, "episodes": n, "routes": len({r["trajectory_id"] for r in rows}),
            "stopped": sum(r["stopped"] for r in rows), "steps": float(np.mean([r["steps"] for r in rows])),
            "per_category": per_category}


def reached(episode: dict) -> bool:
    """A perfect stop succeeds: some decision (or the end) stood within the success radius."""
    distances = [float(d["distance_to_goal_m"]) for d in episode["decisions"]] + [float(episode["final_distance_m"])]
    return min(distances) <= float(episode["success_radius_m"])


def oracle_rate(episodes: list[dict]) -> float:
    """The ceiling of any stop rule: the share of episodes a perfect stop would win."""
    return 100.0 * sum(reached(e) for e in episodes) / max(len(episodes), 1)


FIRINGS = ("inside", "before_reaching", "after_leaving", "motion_never_reached",
           "never_fired_ended_inside", "missed_the_circle", "never_fired_never_reached")


def first_firing(episodes: list[dict], rule: StopRule) -> dict[str, int]:
    """Where a rule's first firing falls relative to the success circle, per episode: inside it;
    before the motion first reached it or after it left it; in an episode whose motion never
    reaches it; or never (the run ending inside the circle, which counts as a success; through a
    circle the motion did reach; or never near it). A per-decision separation of near from far
    says little about SR without this (H3 and H4, research/recipes/recipe_stop_many_rollouts.sh)."""
    counts = dict.fromkeys(FIRINGS, 0)
    for e in episodes:
        decisions = e["decisions"]
        inside = [float(d["distance_to_goal_m"]) <= float(e["success_radius_m"]) for d in decisions]
        i = first_stop(decisions, rule)
        if i is None:
            ended_inside = float(e["final_distance_m"]) <= float(e["success_radius_m"])  # as replay
            counts["never_fired_ended_inside" if ended_inside else
                   "missed_the_circle" if any(inside) else "never_fired_never_reached"] += 1
        elif inside[i]:
            counts["inside"] += 1
        elif not any(inside):
            counts["motion_never_reached"] += 1
        else:
            counts["before_reaching" if i < inside.index(True) else "after_leaving"] += 1
    return counts


def separation(episodes: list[dict], signal: str = "score") -> float:
    """Area under the ROC curve of a signal (the stop score by default) for "this decision stands
    within the success radius", over every traced decision (0.5: no better than chance; NaN with
    one class or without the signal)."""
    values = [signal_values(e["decisions"], signal) for e in episodes]
    decisions = [(float(v), float(d["distance_to_goal_m"]) <= float(e["success_radius_m"]))
                 for e, vs in zip(episodes, values) for d, v in zip(e["decisions"], vs)]
    if not all(math.isfinite(v) for v, _ in decisions):
        return math.nan
    positive = np.array([p for _, p in decisions], dtype=bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if not n_pos or not n_neg:
        return math.nan
    ranks = rankdata([-score for score, _ in decisions])  # a low score means near
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def calibration(episodes: list[dict]) -> dict[str, dict]:
    """How well each head's metres track the true distance, over every traced decision: Pearson
    r, and the median prediction within the success radius and beyond twice it. A head that
    reads progress instead of the goal shows the same low medians near and far (E7's did)."""
    decisions = [(d, float(e["success_radius_m"])) for e in episodes for d in e["decisions"]]
    true = np.array([float(d["distance_to_goal_m"]) for d, _ in decisions])
    radius = np.array([r for _, r in decisions])
    out = {}
    for signal in ("distance_head_m", "goal_head_m"):
        predicted = np.concatenate([signal_values(e["decisions"], signal) for e in episodes]) if episodes else np.array([])
        ok = np.isfinite(predicted)
        if ok.sum() < 2:
            continue
        near, far = ok & (true <= radius), ok & (true > 2 * radius)
        r = np.corrcoef(predicted[ok], true[ok])[0, 1] if np.std(predicted[ok]) > 0 else math.nan
        out[signal] = {"r": float(r), "decisions": int(ok.sum()),
                       "median_near_m": float(np.median(predicted[near])) if near.any() else math.nan,
                       "median_far_m": float(np.median(predicted[far])) if far.any() else math.nan}
    return out


def default_rules(episodes: list[dict]) -> list[StopRule]:
    """The sweep: each available signal over a threshold grid, once and twice in a row."""
    have = {s for s in SIGNALS if any(np.isfinite(signal_values(e["decisions"], s)).any() for e in episodes)}
    # score: normalised distance (stop_threshold 0.15) up to 0.3; 1 - p of the classification
    # modes (1 - stop_probability, 0.5 by default) up to 0.7
    grids = {"score": [0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7],
             "distance_head_m": [], "goal_head_m": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
             "mean_m": [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}
    rules = [StopRule(signal, t, k) for signal in SIGNALS if signal in have and signal != "own"
             for k in (1, 2) for t in grids[signal]]
    if {"goal_head_m", "own"} <= have:  # a landmark head's stop, the own one where it has found nothing
        rules += [StopRule("goal_head_m", t, k, fallback=True) for k in (1, 2) for t in grids["goal_head_m"]]
    return rules + ([StopRule("own", 0.5)] if "own" in have else [])


def by_landmark_kind(episodes: list[dict], rule: StopRule, kinds: dict[str, str]) -> dict[str, dict]:
    """SR and ceiling of a rule per kind of stop clause (research.landmarks.scenes'
    episode_landmark_kinds: "object", "door", "room"); episodes without a kind are left out."""
    out = {}
    for kind in sorted(set(kinds.values())):
        members = [e for e in episodes if kinds.get(str(e["episode_id"])) == kind]
        if members:
            out[kind] = {"episodes": len(members),
                         "SR": 100.0 * sum(replay(e, rule)["success"] for e in members) / len(members),
                         "ceiling": oracle_rate(members)}
    return out


def load_traces(path: Path) -> list[dict]:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable stop-trace file ({error})") from error
    episodes = data.get("episodes") if isinstance(data, dict) else None
    if not episodes:
        raise ValueError(f"{path}: no traced episodes (write them with in_process eval --never-stop --trace)")
    options = data.get("options", {})
    if not (options.get("never_stop", False) or options.get("teacher_forced", False)):
        raise ValueError(f"{path}: traced with stopping enabled; only a --never-stop run (or "
                         "stop_signals on never-stop rollout bags) holds every rule's episode")
    return episodes


def markdown(results: list[dict], ceiling: float) -> str:
    categories = sorted({c for r in results for c in r["per_category"]})
    head = ["rule", "SR", "95 % CI", "stopped", "mean steps", *categories]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        runs = r.get("SR_runs", [])
        sr = f"{r['SR']:.1f}" + (" (" + " / ".join(f"{v:.1f}" for v in runs) + ")" if len(runs) > 1 else "")
        cells = [r["rule"], sr, f"[{r['SR_low']:.0f}, {r['SR_high']:.0f}]",
                 f"{r['stopped']}/{r['episodes']}", f"{r['steps']:.1f}",
                 *[f"{r['per_category'].get(c, math.nan):.1f}" for c in categories]]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"\nCeiling (a perfect stop on this motion): SR {ceiling:.1f}; "
                 f"{results[0]['episodes'] if results else 0} episodes, "
                 f"{results[0]['routes'] if results else 0} routes.")
    return "\n".join(lines)


def plot_calibration(episodes: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    true = np.concatenate([[d["distance_to_goal_m"] for d in e["decisions"]] for e in episodes])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharex=True, sharey=True)
    for ax, (signal, title) in zip(axes, (("distance_head_m", "distance head"), ("goal_head_m", "goal head"))):
        predicted = np.concatenate([signal_values(e["decisions"], signal) for e in episodes])
        ax.scatter(true, predicted, s=3, alpha=0.3)
        ax.plot([0, 10], [0, 10], "k--", lw=1)
        ax.axvline(3.0, color="g", lw=1)
        ax.set_title(f"{title} ({len(true)} decisions)")
        ax.set_xlabel("true geodesic distance to the goal [m]")
        ax.set_xlim(0, 12)
        ax.set_ylim(0, 11)
    axes[0].set_ylabel("predicted distance [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate_runs(runs: list[list[dict]], rule: StopRule) -> dict:
    """The rule on several traced runs of the same episodes (sampler seeds): SR pooled over all
    runs, with each run's SR; the interval is the pooled Wilson one (runs of one episode are not
    independent, so it is narrower than the truth, while the seed noise is averaged out)."""
    pooled = evaluate_rule([e for run in runs for e in run], rule)
    pooled["SR_runs"] = [evaluate_rule(run, rule)["SR"] for run in runs]
    return pooled


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m research.stops.stop_rules",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("traces", type=Path, nargs="+",
                        help="stop_traces.json of in_process eval --never-stop --trace runs (several: "
                             "other sampler seeds of the same episodes, pooled)")
    parser.add_argument("--out", type=Path, default=None, help="write stop_rules.md/json and the PNG here")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="the dataset the traces ran on: adds the own and the best rule's SR per kind of "
                             "stop clause (an object, a doorway, a room)")
    parser.add_argument("--split", default="train", help="with --dataset: the traces' split (default train)")
    args = parser.parse_args(argv)
    try:
        runs = [load_traces(path) for path in args.traces]
    except ValueError as error:
        parser.error(str(error))
    ids = [sorted(e["episode_id"] for e in run) for run in runs]
    if any(other != ids[0] for other in ids[1:]):
        parser.error("the trace files hold different episodes; pool only seeds of the same episodes")
    episodes = [e for run in runs for e in run]
    scored = sorted(((evaluate_runs(runs, rule), rule) for rule in default_rules(episodes)),
                    key=lambda pair: -pair[0]["SR"])
    results = [result for result, _ in scored]
    table = markdown(results, oracle_rate(episodes))
    for signal, c in calibration(episodes).items():
        table += (f"\n{signal}: r {c['r']:.2f} with the true distance; median prediction "
                  f"{c['median_near_m']:.2f} m within the success radius, {c['median_far_m']:.2f} m "
                  f"beyond twice it ({c['decisions']} decisions).")
    table += f"\nStop score: AUROC {separation(episodes):.2f} for a decision within the success radius."
    goal_auroc = separation(episodes, "goal_head_m")
    if math.isfinite(goal_auroc):
        table += f" Goal head's distance: AUROC {goal_auroc:.2f}."
    if all(np.isfinite(signal_values(e["decisions"], "own")).all() for e in episodes):
        table += "\nOwn rule's first firing, episodes: " + ", ".join(
            f"{k.replace('_', ' ')} {v}" for k, v in first_firing(episodes, StopRule("own", 0.5)).items()) + "."
    if args.dataset is not None:
        from difnav_sim.tasks.episode import load_r2r, split_path
        from ..landmarks.scenes import episode_landmark_kinds

        kinds = episode_landmark_kinds(load_r2r(split_path(args.dataset, args.split)))
        for rule in dict.fromkeys([StopRule("own", 0.5), scored[0][1]]):
            table += f"\nBy stop clause, {rule.name}: " + "; ".join(
                f"{kind} {v['SR']:.1f} (ceiling {v['ceiling']:.1f}, {v['episodes']} episodes)"
                for kind, v in by_landmark_kind(episodes, rule, kinds).items()) + "."
    if len(runs) > 1:
        table += f"\n{len(runs)} runs pooled; per run, the best rule: " + ", ".join(
            f"{v:.1f}" for v in results[0]["SR_runs"])
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "stop_rules.md").write_text(table + "\n")
        (args.out / "stop_rules.json").write_text(json.dumps(results, indent=1))
        plot_calibration(episodes, args.out / "stop_calibration.png")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
