"""Evaluation outputs a person can look at: per-episode JSON and CSV, per-category metric tables
(markdown), and top-down PNGs of trajectories with the reference path and diffusion samples."""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

TABLE_METRICS = (("TL", "trajectory_length", 1.0), ("NE", "navigation_error", 1.0),
                 ("OSR", "oracle_success", 100.0), ("SR", "success", 100.0),
                 ("SPL", "spl", 100.0), ("nDTW", "ndtw", 100.0), ("SDTW", "sdtw", 100.0),
                 ("Coll.", "collisions", 1.0))


def episode_rows(runs) -> list[dict]:
    rows = []
    for run in runs:
        row = {"episode_id": run.episode_id, "trajectory_id": getattr(run, "trajectory_id", ""),
               "scene_id": run.scene_id,
               "scene_category": run.scene_category or "user", "instruction": run.instruction,
               "wall_time_s": round(run.wall_time_s, 3)}
        row.update({k: (float(v) if isinstance(v, (float, np.floating)) else v)
                    for k, v in run.result.items()})
        rows.append(row)
    return rows


# Rates reported with a 95 % Wilson score interval (sound at the small counts evaluated here).
INTERVAL_METRICS = (("SR", "success"), ("OSR", "oracle_success"))
WILSON_Z = 1.959964


def wilson_interval(successes: float, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial rate, in [0, 1]."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def summarise(rows: list[dict], group_key: str = "scene_category") -> dict[str, dict]:
    """Mean of every table metric per group, plus an 'all' row; SR and OSR also get their 95 %
    Wilson interval (`SR_low`, `SR_high`), and `routes` counts the distinct trajectories."""
    groups = defaultdict(list)
    for row in rows:
        groups[row[group_key]].append(row)
        groups["all"].append(row)
    summary = {}
    for name, members in sorted(groups.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        summary[name] = {"episodes": len(members),
                         "routes": len({m.get("trajectory_id") or m["episode_id"] for m in members})}
        for label, key, scale in TABLE_METRICS:
            summary[name][label] = float(np.mean([float(m[key]) for m in members])) * scale
        for label, key in INTERVAL_METRICS:
            low, high = wilson_interval(sum(float(m[key]) > 0.5 for m in members), len(members))
            summary[name][f"{label}_low"], summary[name][f"{label}_high"] = 100.0 * low, 100.0 * high
    return summary


def markdown_table(summary: dict[str, dict], title: str = "category") -> str:
    """Per-group metrics; SR and OSR with their 95 % Wilson interval in brackets."""
    labels = [label for label, _, _ in TABLE_METRICS]
    lines = [f"| {title} | episodes | routes | " + " | ".join(labels) + " |",
             "|---|---:|---:|" + "---:|" * len(labels)]

    def cell(values, label):
        if label in ("TL", "NE", "Coll."):
            return f"{values[label]:.2f}"
        if f"{label}_low" in values:
            return f"{values[label]:.1f} [{values[label + '_low']:.0f}, {values[label + '_high']:.0f}]"
        return f"{values[label]:.1f}"

    for name, values in summary.items():
        lines.append(f"| {name} | {values['episodes']} | {values.get('routes', '-')} | " +
                     " | ".join(cell(values, label) for label in labels) + " |")
    return "\n".join(lines)


def comparison_table(summaries: dict[str, dict]) -> str:
    """One row per evaluated run (label -> its summarise() output): the 'all' metrics with SR's
    interval, then SR per category. For DAgger rounds, ablations and recipe levers side by side."""
    categories = sorted({c for summary in summaries.values() for c in summary if c != "all"})
    lines = ["| run | episodes | routes | SR [95 % CI] | OSR | SPL | Coll. | " +
             " | ".join(f"SR {c}" for c in categories) + " |",
             "|---|---:|---:|---:|---:|---:|---:|" + "---:|" * len(categories)]
    for label, summary in summaries.items():
        a = summary["all"]
        per_category = [f"{summary[c]['SR']:.1f}" if c in summary else "-" for c in categories]
        lines.append(f"| {label} | {a['episodes']} | {a.get('routes', '-')} | {a['SR']:.1f} "
                     f"[{a['SR_low']:.0f}, {a['SR_high']:.0f}] | {a['OSR']:.1f} | {a['SPL']:.1f} | "
                     f"{a['Coll.']:.2f} | " + " | ".join(per_category) + " |")
    return "\n".join(lines)


def read_episode_rows(folder: Path) -> list[dict]:
    """The episodes.csv that evaluate and in_process write, as summarise() reads it (the
    metrics as numbers: the CSV writes success as True/False)."""
    with open(Path(folder) / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    flags = {"True": 1.0, "False": 0.0}
    for row in rows:
        for _, key, _ in TABLE_METRICS:
            if key in row:
                row[key] = flags[row[key]] if row[key] in flags else float(row[key])
    return rows


def common_episodes(runs: dict[str, list[dict]]) -> dict[str, list[dict]]:
    """Each run's rows restricted to the episode ids every run has, in the first run's order: so
    that a run on a subset (fewer episodes per category) is compared on the same episodes."""
    shared = set.intersection(*({row["episode_id"] for row in rows} for rows in runs.values()))
    position = {row["episode_id"]: i for i, row in enumerate(next(iter(runs.values())))}
    return {label: sorted((row for row in rows if row["episode_id"] in shared),
                          key=lambda row: position[row["episode_id"]]) for label, rows in runs.items()}


def paired_difference(base: list[dict], other: list[dict], key: str = "success",
                      scale: float = 100.0, seed: int = 0) -> dict:
    """other - base on the episodes both have, judged by route: the per-route mean difference
    (instructions of one route are not independent), its mean, and a 95 % bootstrap interval over
    routes (scipy.stats.bootstrap, percentile). The interval is the difference itself when every
    route differs alike (nothing to resample)."""
    from scipy.stats import bootstrap

    values = {row["episode_id"]: float(row[key]) for row in base}
    per_route = defaultdict(list)
    for row in other:
        if row["episode_id"] in values:
            route = row.get("trajectory_id") or row["episode_id"]
            per_route[route].append(float(row[key]) - values[row["episode_id"]])
    if not per_route:
        raise ValueError("the two runs share no episode")
    diffs = np.array([np.mean(d) for d in per_route.values()]) * scale
    mean = float(diffs.mean())
    if len(diffs) < 2 or np.allclose(diffs, diffs[0]):
        low = high = mean
    else:
        result = bootstrap((diffs,), np.mean, confidence_level=0.95, method="percentile",
                           n_resamples=10000, rng=np.random.default_rng(seed))
        low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    return {"difference": mean, "low": low, "high": high, "routes": len(diffs),
            "episodes": sum(len(d) for d in per_route.values())}


def paired_table(runs: dict[str, list[dict]]) -> str:
    """Every run against the first on the same episodes: SR and collisions per episode, each
    difference with its 95 % bootstrap interval over routes."""
    labels = list(runs)
    base = runs[labels[0]]
    lines = [f"| run - {labels[0]} | episodes | routes | SR difference [95 % CI, routes] | "
             "Coll. difference [95 % CI, routes] |", "|---|---:|---:|---|---|"]
    for label in labels[1:]:
        sr = paired_difference(base, runs[label], "success", 100.0)
        coll = paired_difference(base, runs[label], "collisions", 1.0)
        lines.append(f"| {label} | {sr['episodes']} | {sr['routes']} | {sr['difference']:+.1f} "
                     f"[{sr['low']:+.1f}, {sr['high']:+.1f}] | {coll['difference']:+.2f} "
                     f"[{coll['low']:+.2f}, {coll['high']:+.2f}] |")
    return "\n".join(lines)


def write_results(out_dir: Path, rows: list[dict], summary: dict, extra: dict | None = None) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "episodes.json").write_text(json.dumps(rows, indent=2))
    if rows:
        with open(out_dir / "episodes.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
            writer.writeheader()
            writer.writerows(rows)
    (out_dir / "summary.json").write_text(json.dumps({"summary": summary, **(extra or {})},
                                                     indent=2))
    (out_dir / "summary.md").write_text(markdown_table(summary) + "\n")


def plot_run(run, scene, out_png: Path) -> None:
    """Top-down picture of one episode: scene, reference path, trajectory, every decision's samples."""
    from difnav_sim.visualization import plot_topdown

    samples = np.concatenate(run.samples) if run.samples else None
    verdict = "success" if run.result.get("success") else "failure"
    plot_topdown(scene, out_png, trajectory=run.trajectory, reference_path=run.reference_path,
                 samples=samples,
                 title=f"episode {run.episode_id} ({verdict}, SPL {run.result.get('spl', 0):.2f})\n"
                       f"{run.instruction[:110]}")
