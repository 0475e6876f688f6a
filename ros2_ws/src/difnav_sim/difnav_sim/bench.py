"""`python -m difnav_sim.bench [--out DIR]`: the simulator's whole benchmark in one run.

Rendering (ms per 12-view panorama at 64, 128 and 224 px, a top-down PNG of each category's
scene with rooms, objects and a reference path, and a panorama strip) from bench_render, then
navigation (navigability build, geodesic field, shortest path, oracle call and ms per executed
step) from bench_navigation.
"""

import argparse
import sys

from difnav_sim import bench_navigation, bench_render


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m difnav_sim.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="out/bench_sim", help="directory of the PNGs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print("== rendering")
    code = bench_render.main(["--out", args.out, "--seed", str(args.seed)])
    print("\n== navigation")
    return code or bench_navigation.main(["--seed", str(args.seed)])


if __name__ == "__main__":
    sys.exit(main())
