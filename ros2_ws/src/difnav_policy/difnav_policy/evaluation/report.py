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
        row = {"episode_id": run.episode_id, "scene_id": run.scene_id,
               "scene_category": run.scene_category or "user", "instruction": run.instruction,
               "wall_time_s": round(run.wall_time_s, 3)}
        row.update({k: (float(v) if isinstance(v, (float, np.floating)) else v)
                    for k, v in run.result.items()})
        rows.append(row)
    return rows


def summarise(rows: list[dict], group_key: str = "scene_category") -> dict[str, dict]:
    """Mean of every table metric per group, plus an 'all' row."""
    groups = defaultdict(list)
    for row in rows:
        groups[row[group_key]].append(row)
        groups["all"].append(row)
    summary = {}
    for name, members in sorted(groups.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        summary[name] = {"episodes": len(members)}
        for label, key, scale in TABLE_METRICS:
            summary[name][label] = float(np.mean([float(m[key]) for m in members])) * scale
    return summary


def markdown_table(summary: dict[str, dict], title: str = "category") -> str:
    labels = [label for label, _, _ in TABLE_METRICS]
    lines = [f"| {title} | episodes | " + " | ".join(labels) + " |",
             "|---|---:|" + "---:|" * len(labels)]
    for name, values in summary.items():
        lines.append(f"| {name} | {values['episodes']} | " +
                     " | ".join(f"{values[label]:.2f}" if label in ("TL", "NE", "Coll.")
                                else f"{values[label]:.1f}" for label in labels) + " |")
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
