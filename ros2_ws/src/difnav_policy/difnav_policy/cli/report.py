"""`python -m difnav_policy.cli.report LABEL=DIR ...`: the comparison table of evaluation output
folders (evaluation.report.comparison_table)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..evaluation.report import comparison_table


def main(argv=None) -> int:
    """`python -m difnav_policy.cli.report LABEL=DIR ...`: the comparison table of
    evaluation output folders (each holding the summary.json that evaluate and in_process write)."""
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.report", description=main.__doc__)
    parser.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    summaries = {}
    for spec in args.runs:
        label, sep, folder = spec.partition("=")
        if not sep or not label or not folder:
            parser.exit(2, f"report: error: {spec!r} is not LABEL=DIR\n")
        path = Path(folder) / "summary.json"
        try:
            summaries[label] = json.loads(path.read_text())["summary"]
        except (OSError, ValueError, KeyError) as error:
            parser.exit(2, f"report: error: {path}: no evaluation summary ({error})\n")
    table = comparison_table(summaries)
    print(table)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
