"""Episode bag size and speed: MB per decision, write and read time per bag, per bag encoding.

python -m difnav_policy.bench_bags BAG_DIR [BAG_DIR ...] [--variants none,zstd:3,zstd:9]
                                   [--storage mcap] [--repeats 1] [--json PATH]

Every complete episode bag under each BAG_DIR is read once (its own compression does not
matter) and written again, into a temporary directory, by write_episode_record in each variant:

    none            uncompressed: the writer of before, the reference (ratio 1)
    zstd:L          zstd chunk compression at level L (mcap; sqlite3: per-message, level 3)
    zstd:L/16UC1    the same with 16UC1 millimetre depth instead of 32FC1 metres

For each it prints MB per decision (all files of the bag directory over the decisions read
back), MB per bag, the ratio to `none`, the mean write and read (read_episode_bag with images)
time per bag, and checks the round trip: rgb equal, 32FC1 depth bit-exact (NaN where NaN), 16UC1
depth within 0.5 mm (its worst error is printed). Times are wall clock on whatever else the
machine runs: compare variants of one run. Episodes to measure come from, e.g.:

    python -m difnav_policy.cli.in_process collect --split val_seen --episodes 6 \\
        --width 128 --out /tmp/bagbench_128
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .data.bags import (
    DEFAULT_COMPRESSION,
    DEFAULT_ZSTD_LEVEL,
    list_episode_bags,
    read_episode_bag,
    write_episode_record,
)
from .data.records import EpisodeRecord

DEFAULT_VARIANTS = f"none,zstd:3,zstd:{DEFAULT_ZSTD_LEVEL},zstd:{DEFAULT_ZSTD_LEVEL}/16UC1"
MB = 1e6


@dataclass(frozen=True)
class Variant:
    name: str
    compression: str
    level: int | None
    depth_encoding: str

    @classmethod
    def parse(cls, text: str) -> Variant:
        """none | zstd[:LEVEL][/16UC1|/32FC1]"""
        spec, _, depth = text.strip().partition("/")
        method, _, level = spec.partition(":")
        if method not in ("none", "zstd") or (method == "none" and level):
            raise ValueError(f"variant {text!r}: expected none or zstd[:LEVEL][/16UC1]")
        return cls(text.strip(), method, int(level) if level else None, depth or "32FC1")


@dataclass
class Row:
    source: str
    variant: str
    bags: int
    decisions: int
    view: str
    mb_per_decision: float
    mb_per_bag: float
    ratio: float
    write_s_per_bag: float
    read_s_per_bag: float
    max_depth_error_m: float


def bag_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _check_round_trip(back: EpisodeRecord, record: EpisodeRecord, depth_encoding: str) -> float:
    """The worst depth error [m] of a bag read back; AssertionError when it is not as stated."""
    if len(back.decisions) != len(record.decisions):
        raise AssertionError(f"{record.episode_id}: {len(back.decisions)} decisions read back, "
                             f"{len(record.decisions)} written")
    worst = 0.0
    for a, b in zip(back.decisions, record.decisions):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        if depth_encoding == "32FC1":
            np.testing.assert_array_equal(a.depth, b.depth)
        else:
            worst = max(worst, float(np.max(np.abs(a.depth.astype(np.float64) - b.depth))))
    if worst > 0.0005 + 1e-5:  # half a millimetre, plus float32 rounding up to 65 m
        raise AssertionError(f"{record.episode_id}: 16UC1 depth off by {worst * 1000:.3f} mm")
    return worst


def bench_records(records: list[EpisodeRecord], variants: list[Variant], storage: str = "mcap",
                  repeats: int = 1, source: str = "") -> list[Row]:
    """One Row per variant: every record written and read back `repeats` times."""
    decisions = sum(len(r.decisions) for r in records)
    if not records or decisions == 0:
        raise ValueError(f"{source or 'records'}: no episode with decisions to measure")
    shape = records[0].decisions[0].rgb.shape  # [V, H, W, 3]
    view = f"{shape[0]}x{shape[2]}x{shape[1]}"
    rows: list[Row] = []
    reference: float | None = None
    with tempfile.TemporaryDirectory(prefix="bench_bags_") as tmp:
        for variant in variants:
            writes, reads, sizes, worst = [], [], [], 0.0
            for repeat in range(repeats):
                for i, record in enumerate(records):
                    path = Path(tmp) / f"{i}_{repeat}"
                    t0 = time.perf_counter()
                    write_episode_record(path, record, storage=storage,
                                         compression=variant.compression,
                                         compression_level=variant.level,
                                         depth_encoding=variant.depth_encoding)
                    t1 = time.perf_counter()
                    back = read_episode_bag(path)
                    t2 = time.perf_counter()
                    writes.append(t1 - t0)
                    reads.append(t2 - t1)
                    if repeat == 0:
                        sizes.append(bag_bytes(path))
                        worst = max(worst, _check_round_trip(back, record, variant.depth_encoding))
                    shutil.rmtree(path)
            total = float(sum(sizes))
            if reference is None:
                reference = total
            rows.append(Row(source=source, variant=variant.name, bags=len(records),
                            decisions=decisions, view=view, mb_per_decision=total / decisions / MB,
                            mb_per_bag=total / len(records) / MB, ratio=reference / total,
                            write_s_per_bag=statistics.mean(writes),
                            read_s_per_bag=statistics.mean(reads), max_depth_error_m=worst))
    return rows


def format_table(rows: list[Row]) -> str:
    lines = ["| bags | views (VxWxH) | decisions | variant | MB/decision | MB/bag | ratio | "
             "write s/bag | read s/bag | max depth error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = "exact" if r.max_depth_error_m == 0 else f"{r.max_depth_error_m * 1000:.2f} mm"
        lines.append(f"| {r.source} | {r.view} | {r.decisions} | {r.variant} | "
                     f"{r.mb_per_decision:.4f} | {r.mb_per_bag:.2f} | {r.ratio:.1f}x | "
                     f"{r.write_s_per_bag:.3f} | {r.read_s_per_bag:.3f} | {err} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_policy.bench_bags",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("bag_dirs", nargs="+", type=Path, help="directories of episode bags")
    parser.add_argument("--variants", default=DEFAULT_VARIANTS,
                        help=f"comma-separated; the first is the reference (default {DEFAULT_VARIANTS})")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    parser.add_argument("--repeats", type=int, default=1, help="writes and reads of each bag per variant")
    parser.add_argument("--max-bags", type=int, default=None, help="at most this many bags per directory")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    variants = [Variant.parse(v) for v in args.variants.split(",") if v.strip()]
    if not variants:
        parser.error("no variants")
    rows: list[Row] = []
    for bag_dir in args.bag_dirs:
        bags = list_episode_bags(bag_dir)[:args.max_bags]
        if not bags:
            parser.error(f"{bag_dir}: no complete episode bags")
        records = [read_episode_bag(b) for b in bags]
        rows += bench_records(records, variants, args.storage, max(1, args.repeats), str(bag_dir))
    print(f"storage {args.storage}; writer default: {DEFAULT_COMPRESSION} level {DEFAULT_ZSTD_LEVEL}; "
          f"ratio = size of the first variant / size")
    print(format_table(rows))
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
