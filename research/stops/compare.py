"""Paired comparison of two checkpoints on the same episodes, counted by routes.

Two never-stop traced runs of the same episodes (`in_process eval --never-stop --trace`, one
file per sampler seed) are replayed with each checkpoint's own stop rule (stop_rules). The
instructions of one route share its start, goal and motion, so they are not independent
trials: the unit of the comparison is the route.

- SR of A and B, and their difference, pooled over the runs;
- episodes won and lost (B succeeds where A fails, and the reverse), run i of A against run i
  of B (the same sampler seed);
- routes better, worse and tied (a route's SR over its instructions and runs), with a two-sided
  sign test over the routes that differ;
- a 95 % interval of the SR difference from a bootstrap over routes (resampled with
  replacement, their episodes and runs kept together);
- the same difference for the ceiling (a perfect stop on each checkpoint's motion), which
  tells a change of the motion from a change of the stop.

`python -m research.stops.compare --a A_S0.json [A_S1.json ...] --b B_S0.json
[B_S1.json ...] [--names A B] [--rule-b SIGNAL THRESHOLD DECISIONS] [--out DIR]` prints the
table and writes compare.md/json. --rule-b replays B with another stop rule than its own (for
example a stop on the goal head, chosen on a held-out part of train, against the own stop on the
same traces: --a and --b may be the same files).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.stats import binomtest

from .stop_rules import StopRule, load_traces, reached, replay

OWN_RULE = StopRule("own", 0.5)


def outcomes(runs: Sequence[list[dict]], rule: StopRule = OWN_RULE) -> dict[str, np.ndarray]:
    """Per episode id, [runs, 2] booleans: (success with `rule`, success with a perfect stop)."""
    table: dict[str, list[tuple[bool, bool]]] = defaultdict(list)
    for run in runs:
        for episode in run:
            table[str(episode["episode_id"])].append((replay(episode, rule)["success"], reached(episode)))
    return {k: np.array(v, dtype=bool) for k, v in table.items()}


def check_paired(a_runs: Sequence[list[dict]], b_runs: Sequence[list[dict]]) -> None:
    if not a_runs or len(a_runs) != len(b_runs):
        raise ValueError(f"give as many runs of B as of A (sampler seeds paired), got {len(a_runs)} "
                         f"and {len(b_runs)}")
    ids = [sorted(str(e["episode_id"]) for e in run) for run in (*a_runs, *b_runs)]
    if any(other != ids[0] for other in ids[1:]):
        raise ValueError("the runs hold different episodes; compare runs of the same episodes")
    if len(set(ids[0])) != len(ids[0]):
        raise ValueError("a run holds an episode twice")


def route_totals(table: dict[str, np.ndarray], episodes: Sequence[dict]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The routes of the episodes (sorted), per route the summed successes [R, 2] of the
    outcomes table (with the rule, with a perfect stop) over its instructions and runs, and its
    trials [R]."""
    route_of = {str(e["episode_id"]): str(e["trajectory_id"]) for e in episodes}
    routes = sorted(set(route_of.values()))
    index = {r: i for i, r in enumerate(routes)}
    sums, trials = np.zeros((len(routes), 2)), np.zeros(len(routes))
    for key, done in table.items():
        sums[index[route_of[key]]] += done.sum(axis=0)
        trials[index[route_of[key]]] += done.shape[0]
    return routes, sums, trials


def category_sr(table: dict[str, np.ndarray], episodes: Sequence[dict]) -> dict[str, float]:
    """SR per scene category of the outcomes table, each episode's mean over the runs."""
    categories: dict[str, list[float]] = defaultdict(list)
    for e in episodes:
        categories[e["scene_category"]].append(table[str(e["episode_id"])][:, 0].mean())
    return {c: 100.0 * float(np.mean(v)) for c, v in sorted(categories.items())}


def compare(a_runs: Sequence[list[dict]], b_runs: Sequence[list[dict]], rule: StopRule = OWN_RULE,
            resamples: int = 10000, seed: int = 0, rule_b: StopRule | None = None) -> dict:
    """The paired, route-level comparison of B against A (see the module docstring); B is
    replayed with rule_b where given, else with `rule` as A."""
    check_paired(a_runs, b_runs)
    rule_b = rule if rule_b is None else rule_b
    a, b = outcomes(a_runs, rule), outcomes(b_runs, rule_b)
    episodes = {str(e["episode_id"]): e for e in a_runs[0]}
    routes, a_sums, trials = route_totals(a, a_runs[0])
    per_route = np.stack([a_sums, route_totals(b, a_runs[0])[1]], axis=-1)  # [R, 2 (sr, ceiling), 2 (a, b)]

    def points(route_sums: np.ndarray, route_trials: np.ndarray) -> np.ndarray:
        return 100.0 * route_sums.sum(axis=0) / route_trials.sum()  # [2 (sr, ceiling), 2 (a, b)]

    observed = points(per_route, trials)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(routes), size=(resamples, len(routes)))
    boot = np.stack([points(per_route[d], trials[d]) for d in draws])  # [R, 2, 2]
    deltas = boot[:, :, 1] - boot[:, :, 0]
    route_sr = per_route[:, 0, :] / trials[:, None]
    better = int((route_sr[:, 1] > route_sr[:, 0]).sum())
    worse = int((route_sr[:, 1] < route_sr[:, 0]).sum())
    won = int(sum((b[k][:, 0] & ~a[k][:, 0]).sum() for k in episodes))
    lost = int(sum((a[k][:, 0] & ~b[k][:, 0]).sum() for k in episodes))
    a_categories, b_categories = category_sr(a, a_runs[0]), category_sr(b, a_runs[0])
    categories = {c: [a_categories[c], b_categories[c]] for c in a_categories}
    return {
        "rule": rule.name if rule_b == rule else f"A: {rule.name}, B: {rule_b.name}", "episodes": len(episodes), "routes": len(routes), "runs": len(a_runs),
        "SR": observed[0].tolist(), "ceiling": observed[1].tolist(),
        "SR_delta": float(observed[0, 1] - observed[0, 0]),
        "SR_delta_interval": np.percentile(deltas[:, 0], [2.5, 97.5]).tolist(),
        "ceiling_delta": float(observed[1, 1] - observed[1, 0]),
        "ceiling_delta_interval": np.percentile(deltas[:, 1], [2.5, 97.5]).tolist(),
        "episodes_won": won, "episodes_lost": lost,
        "routes_better": better, "routes_worse": worse, "routes_tied": len(routes) - better - worse,
        "sign_test_p": float(binomtest(better, better + worse).pvalue) if better + worse else 1.0,
        "per_category": categories,
    }


def markdown(result: dict, names: Sequence[str] = ("A", "B")) -> str:
    a, b = names
    lo, hi = result["SR_delta_interval"]
    clo, chi = result["ceiling_delta_interval"]
    lines = [
        f"{b} against {a}: {result['episodes']} episodes, {result['routes']} routes, "
        f"{result['runs']} paired runs, {result['rule']}.",
        "",
        f"| | {a} | {b} | {b} - {a} | 95 % interval (routes resampled) |",
        "|---|---:|---:|---:|---|",
        f"| SR | {result['SR'][0]:.1f} | {result['SR'][1]:.1f} | {result['SR_delta']:+.1f} | [{lo:+.1f}, {hi:+.1f}] |",
        f"| ceiling (a perfect stop) | {result['ceiling'][0]:.1f} | {result['ceiling'][1]:.1f} | "
        f"{result['ceiling_delta']:+.1f} | [{clo:+.1f}, {chi:+.1f}] |",
    ]
    for category, (x, y) in result["per_category"].items():
        lines.append(f"| SR, {category} | {x:.1f} | {y:.1f} | {y - x:+.1f} | |")
    lines += ["",
              f"Episodes won {result['episodes_won']}, lost {result['episodes_lost']} (run against run). "
              f"Routes better {result['routes_better']}, worse {result['routes_worse']}, tied "
              f"{result['routes_tied']}; sign test over routes p = {result['sign_test_p']:.3f}."]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m research.stops.compare",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--a", type=Path, nargs="+", required=True,
                        help="stop_traces.json of the reference checkpoint, one per sampler seed")
    parser.add_argument("--b", type=Path, nargs="+", required=True,
                        help="stop_traces.json of the other checkpoint, the same seeds in the same order")
    parser.add_argument("--names", nargs=2, default=("A", "B"), metavar=("A", "B"))
    parser.add_argument("--resamples", type=int, default=10000, help="bootstrap resamples of the routes")
    parser.add_argument("--rule-b", nargs=3, default=None, metavar=("SIGNAL", "THRESHOLD", "DECISIONS"),
                        help="replay B with this stop rule (stop_rules' signals, e.g. goal_head_m 1.5 2) "
                             "instead of its own")
    parser.add_argument("--rule-b-fallback", type=float, default=None, metavar="SEEN_M",
                        help="with --rule-b: B's own stop also ends an episode while its goal head's distance "
                             "has not yet been below SEEN_M (goal_stop_fallback, episode_stop.py)")
    parser.add_argument("--out", type=Path, default=None, help="write compare.md and compare.json here")
    args = parser.parse_args(argv)
    if args.resamples < 1:
        parser.error("--resamples must be >= 1")
    try:
        rule_b = None
        if args.rule_b is not None:
            signal, threshold, decisions = args.rule_b
            fallback = {} if args.rule_b_fallback is None else {"fallback": True, "seen_m": args.rule_b_fallback}
            rule_b = StopRule(signal, float(threshold), int(decisions), **fallback)
        elif args.rule_b_fallback is not None:
            raise ValueError("--rule-b-fallback modifies --rule-b: give both")
        result = compare([load_traces(p) for p in args.a], [load_traces(p) for p in args.b],
                         resamples=args.resamples, rule_b=rule_b)
    except (OSError, ValueError) as error:
        parser.error(str(error))
    table = markdown(result, args.names)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "compare.md").write_text(table + "\n")
        (args.out / "compare.json").write_text(json.dumps({"names": list(args.names), **result}, indent=1))
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
