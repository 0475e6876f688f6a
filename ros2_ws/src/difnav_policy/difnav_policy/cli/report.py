"""`python -m difnav_policy.cli.report LABEL=DIR ...`: the comparison table of evaluation output
folders (evaluation.report.comparison_table); with --common, on the episodes every folder has,
with each run's SR and collision difference against the first, judged by route."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from ..evaluation.report import (comparison_table, common_episodes, paired_table, read_episode_rows,
                                 summarise)


def main(argv=None) -> int:
    """`python -m difnav_policy.cli.report LABEL=DIR ...`: the comparison table of
    evaluation output folders (each holding the summary.json that evaluate and in_process write)."""
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.report", description=main.__doc__)
    parser.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this markdown file")
    parser.add_argument("--common", action="store_true",
                        help="compare on the episodes every folder has (from each episodes.csv), and "
                        "add each run's SR and collision difference against the first with a 95 %% "
                        "bootstrap interval over routes")
    args = parser.parse_args(argv)
    if args.common:
        return _common(parser, args)
    summaries = {}
    for label, folder in _runs(parser, args.runs).items():
        path = folder / "summary.json"
        try:
            summaries[label] = json.loads(path.read_text())["summary"]
        except (OSError, ValueError, KeyError) as error:
            parser.exit(2, f"report: error: {path}: no evaluation summary ({error})\n")
    _write(comparison_table(summaries), args.out)
    return 0


def _runs(parser, specs) -> dict[str, Path]:
    runs = {}
    for spec in specs:
        label, sep, folder = spec.partition("=")
        if not sep or not label or not folder:
            parser.exit(2, f"report: error: {spec!r} is not LABEL=DIR\n")
        runs[label] = Path(folder)
    return runs


def _common(parser, args) -> int:
    rows = {}
    for label, folder in _runs(parser, args.runs).items():
        try:
            rows[label] = read_episode_rows(folder)
        except (OSError, csv.Error) as error:
            parser.exit(2, f"report: error: {folder}: no episodes.csv ({error})\n")
    if len(rows) < 2:
        parser.exit(2, "report: error: --common compares at least two runs\n")
    rows = common_episodes(rows)
    if not next(iter(rows.values())):
        parser.exit(2, "report: error: the runs share no episode\n")
    _write(comparison_table({label: summarise(r) for label, r in rows.items()}) + "\n\n" +
           paired_table(rows), args.out)
    return 0


def _write(table: str, out: Path | None) -> None:
    print(table)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(table + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
