"""`python -m difnav_policy.cli.paper`: the paper's protocol (experiments.paper) from the command
line: run (resumable), report, table (`make paper-table`)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from difnav_policy.experiments.paper import CATEGORIES, PaperProtocol, run, table, write_report
from difnav_policy.resources import package_share_file


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.cli.paper",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("command", choices=("run", "report", "table"))
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES), choices=CATEGORIES,
                        help="run: the categories to run (default all)")
    parser.add_argument("--only-alphas", nargs="+", type=float, default=[],
                        help="run: only the rounds of these alphas (after BC), e.g. the ablation in a "
                             "second process beside the main rounds")
    parser.add_argument("--main-only", action="store_true",
                        help="run: the main alpha's rounds only, not the ablation's (which then runs "
                             "in processes of its own with --only-alphas)")
    parser.add_argument("--prepare-only", action="store_true",
                        help="run: make the dataset and the episode-id lists, nothing else")
    parser.add_argument("--checkpoints", type=Path, default=None,
                        help="table: folder of <category>.pt (default: the bundled paper checkpoints)")
    for field in dataclasses.fields(PaperProtocol):
        flag = "--" + field.name.replace("_", "-")
        if field.type == "bool":
            parser.add_argument(flag, action="store_true", default=None,
                                help=f"PaperProtocol.{field.name} (default {field.default})")
        elif field.type.startswith("tuple"):
            kind = str if "str" in field.type else float
            parser.add_argument(flag, nargs="*", type=kind, default=None,
                                help=f"PaperProtocol.{field.name} (default {field.default})")
        else:
            kind = {"int": int, "float": float, "str": str}[field.type]
            parser.add_argument(flag, type=kind, default=None,
                                help=f"PaperProtocol.{field.name} (default {field.default})")
    args = parser.parse_args(argv)
    overrides = {f.name: (tuple(getattr(args, f.name)) if f.type.startswith("tuple") else getattr(args, f.name))
                 for f in dataclasses.fields(PaperProtocol) if getattr(args, f.name) is not None}
    protocol = PaperProtocol(**overrides)
    try:
        protocol.validate()
    except ValueError as error:
        parser.error(str(error))
    if args.main_only and args.only_alphas:
        parser.error("--main-only and --only-alphas exclude each other")
    if args.command == "run":
        alphas = (protocol.alpha,) if args.main_only else tuple(args.only_alphas)
        return run(args.out, protocol, tuple(args.categories), alphas, args.prepare_only)
    if args.command == "report":
        print(write_report(args.out, protocol))
        return 0
    return table(args.out, protocol, args.checkpoints or package_share_file("checkpoints/paper"))


if __name__ == "__main__":
    raise SystemExit(main())
