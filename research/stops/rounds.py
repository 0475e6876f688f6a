"""The per-round table of a DAgger run: each round's checkpoint on the same episodes, counted by
routes, and each round against the one before.

Every round is given as its never-stop traced runs of the same episodes (`in_process eval
--never-stop --trace`, one stop_traces.json per sampler seed, the seeds in the same order for
every round). Each run is replayed with the checkpoint's own stop (stop_rules), and the table
holds per round:

- SR and the ceiling (a perfect stop on the round's motion), each with a 95 % interval from a
  bootstrap over routes;
- SR per scene category;
- the SR difference to the round before, with its paired interval and the routes better and
  worse (stops.compare), and the same for the last round against the first (the final
  model against BC).

`python -m research.stops.rounds --round E7 E7_S0.json E7_S1.json --round R1 R1_S0.json
R1_S1.json [--round ...] [--out DIR] [--title T]` prints the table and writes rounds.md,
rounds.json and rounds.png (SR and ceiling against the round, with their intervals).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Sequence

import numpy as np

from .compare import OWN_RULE, category_sr, check_paired, compare, outcomes, route_totals
from .stop_rules import StopRule, load_traces


def route_intervals(runs: Sequence[list[dict]], rule: StopRule = OWN_RULE, resamples: int = 10000,
                    seed: int = 0) -> dict[str, list[float]]:
    """SR and ceiling of one checkpoint's runs as [point, low, high], the interval a bootstrap over
    routes (a route's instructions and runs resampled together)."""
    check_paired(runs, runs)
    routes, sums, trials = route_totals(outcomes(runs, rule), runs[0])
    draws = np.random.default_rng(seed).integers(0, len(routes), size=(resamples, len(routes)))
    boot = 100.0 * sums[draws].sum(axis=1) / trials[draws].sum(axis=1)[:, None]  # [R, 2]
    point = 100.0 * sums.sum(axis=0) / trials.sum()
    low, high = np.percentile(boot, [2.5, 97.5], axis=0)
    return {name: [float(point[j]), float(low[j]), float(high[j])] for j, name in enumerate(("SR", "ceiling"))}


def rounds_table(rounds: Sequence[tuple[str, Sequence[list[dict]]]], resamples: int = 10000) -> dict:
    """Per round its SR and ceiling with intervals and categories, and the paired differences to
    the round before and of the last round to the first."""
    if len(rounds) < 2:
        raise ValueError("give at least two rounds (--round NAME RUN [RUN ...] for each)")
    names = [name for name, _ in rounds]
    if len(set(names)) != len(names):
        raise ValueError(f"round names repeat: {names}")
    for name, runs in rounds[1:]:
        try:
            check_paired(rounds[0][1], runs)
        except ValueError as error:
            raise ValueError(f"round {name} against round {names[0]}: {error}") from None
    rows = []
    for i, (name, runs) in enumerate(rounds):
        row = {"round": name, **route_intervals(runs, resamples=resamples),
               "per_category": category_sr(outcomes(runs), runs[0])}
        if i:
            step = compare(rounds[i - 1][1], runs, resamples=resamples)
            row["against_previous"] = {k: step[k] for k in ("SR_delta", "SR_delta_interval", "routes_better",
                                                           "routes_worse", "routes_tied", "sign_test_p")}
        rows.append(row)
    overall = compare(rounds[0][1], rounds[-1][1], resamples=resamples)
    episodes = rounds[0][1][0]
    return {"rounds": rows, "episodes": len(episodes), "routes": len({str(e["trajectory_id"]) for e in episodes}),
            "runs": len(rounds[0][1]),
            "last_against_first": {k: overall[k] for k in ("SR_delta", "SR_delta_interval", "routes_better",
                                                           "routes_worse", "routes_tied", "sign_test_p")}}


def _delta(d: dict) -> str:
    lo, hi = d["SR_delta_interval"]
    return (f"{d['SR_delta']:+.1f} [{lo:+.1f}, {hi:+.1f}] | {d['routes_better']} / {d['routes_worse']} / "
            f"{d['routes_tied']}")


def markdown(table: dict) -> str:
    categories = list(table["rounds"][0]["per_category"])
    lines = [f"{table['episodes']} episodes, {table['routes']} routes, {table['runs']} runs per round; "
             "each checkpoint's own stop; 95 % intervals from a bootstrap over routes.", "",
             "| round | SR | ceiling | " + " | ".join(categories) +
             " | SR - previous round | routes better / worse / tied |",
             "|---|---|---|" + "---:|" * len(categories) + "---|---|"]
    for row in table["rounds"]:
        sr, ceiling = row["SR"], row["ceiling"]
        step = _delta(row["against_previous"]) if "against_previous" in row else " | "
        lines.append(f"| {row['round']} | {sr[0]:.1f} [{sr[1]:.0f}, {sr[2]:.0f}] | {ceiling[0]:.1f} "
                     f"[{ceiling[1]:.0f}, {ceiling[2]:.0f}] | " +
                     " | ".join(f"{row['per_category'][c]:.1f}" for c in categories) + f" | {step} |")
    first, last = table["rounds"][0]["round"], table["rounds"][-1]["round"]
    lines += ["", f"{last} against {first}: " + _delta(table["last_against_first"]).replace(
        " | ", " SR; routes better / worse / tied ") + "."]
    return "\n".join(lines)


def plot(table: dict, out_png: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from difnav_sim.visualization import save_figure

    names = [row["round"] for row in table["rounds"]]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(1.4 * len(names) + 2.5, 3.4))
    for key, label, shift in (("SR", "SR (own stop)", -0.05), ("ceiling", "ceiling (a perfect stop)", 0.05)):
        values = np.array([row[key] for row in table["rounds"]])
        ax.errorbar(x + shift, values[:, 0], yerr=[values[:, 0] - values[:, 1], values[:, 2] - values[:, 0]],
                    marker="o", capsize=4, label=label)
    ax.set_xticks(x, names)
    ax.set_ylim(0, 100)
    ax.set_ylabel("% of episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(title or f"{table['routes']} routes, {table['runs']} runs per round", fontsize=9)
    return save_figure(fig, out_png)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m research.stops.rounds",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--round", nargs="+", action="append", required=True, metavar="NAME_THEN_RUNS",
                        help="a round's name, then its stop_traces.json files (one per sampler seed)")
    parser.add_argument("--resamples", type=int, default=10000, help="bootstrap resamples of the routes")
    parser.add_argument("--title", default="", help="the plot's title")
    parser.add_argument("--out", type=Path, default=None, help="write rounds.md, rounds.json and rounds.png here")
    args = parser.parse_args(argv)
    if args.resamples < 1:
        parser.error("--resamples must be >= 1")
    if any(len(spec) < 2 for spec in args.round):
        parser.error("each --round takes a name and at least one stop_traces.json")
    try:
        table = rounds_table([(spec[0], [load_traces(Path(p)) for p in spec[1:]]) for spec in args.round],
                             resamples=args.resamples)
    except (OSError, ValueError) as error:
        parser.error(str(error))
    text = markdown(table)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "rounds.md").write_text(text + "\n")
        (args.out / "rounds.json").write_text(json.dumps(table, indent=1))
        plot(table, args.out / "rounds.png", args.title)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
