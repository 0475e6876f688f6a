"""Time the panorama assembler per frame: `python -m difnav_policy.robot.bench_assembler`.

Default: 4 cameras of 640x480 RGB-D (rgb8 + 32FC1; --depth-encoding 16UC1 for millimetres) at
yaw 0, 90, 180, 270 deg with --hfov-deg 100 -> 12 views of 64x64 at 90 deg, the node's fill. Prints the time to
build the maps once, the median (and 90th percentile) per frame of PanoramaMaps.assemble on
image buffers wrapped as SourceImage (as the node does with each message's data), and, when
rclpy's message classes import, the same plus wrapping the 8 sensor_msgs/Image messages and
building the difnav_msgs/Panorama (everything the node does per frame but the middleware).
"""

from __future__ import annotations

import argparse
import array
import math
import time

import numpy as np

from difnav_policy.robot.assembler import (DEFAULT_FILL, FILLS, CameraPose, PinholeCamera,
                                           SourceCamera, SourceImage, ViewSpec, build_maps)


def rig(cameras: int, width: int, height: int, hfov_deg: float) -> list[SourceCamera]:
    """Evenly spaced cameras 0.1 m out from base_link, 1.2 m up, looking outward."""
    model = PinholeCamera.from_hfov(width, height, math.radians(hfov_deg))
    yaws = [2 * math.pi * i / cameras for i in range(cameras)]
    return [SourceCamera(name=f"cam{i}",
                         pose=CameraPose(x=0.1 * math.cos(yaw), y=0.1 * math.sin(yaw), z=1.2,
                                         yaw=yaw), rgb=model, depth=model)
            for i, yaw in enumerate(yaws)]


def _median_ms(fn, repeats: int) -> str:
    """Median and 90th percentile wall time, and median CPU time of this thread (on a machine
    shared with other jobs the wall time includes waiting for a core), in ms."""
    fn()  # warm the index caches
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.thread_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
    return (f"median {np.median(wall) * 1e3:.2f} ms per frame (p90 "
            f"{np.percentile(wall, 90) * 1e3:.2f} ms; CPU median {np.median(cpu) * 1e3:.2f} ms)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cameras", type=int, default=4)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--hfov-deg", type=float, default=100.0)
    parser.add_argument("--views", type=int, default=12)
    parser.add_argument("--size", type=int, default=64, help="view width and height [px]")
    parser.add_argument("--rgb-supersample", type=int, default=1)
    parser.add_argument("--depth-encoding", default="32FC1", choices=["32FC1", "16UC1"])
    parser.add_argument("--fill", default=DEFAULT_FILL, choices=FILLS,
                        help=f"what uncovered pixels read (default {DEFAULT_FILL}, the node's)")
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args(argv)

    view = ViewSpec(num_views=args.views, width=args.size, height=args.size)
    cameras = rig(args.cameras, args.width, args.height, args.hfov_deg)
    start = time.perf_counter()
    maps = build_maps(view, cameras, rgb_supersample=args.rgb_supersample, fill=args.fill)
    build_ms = (time.perf_counter() - start) * 1e3

    rng = np.random.default_rng(0)
    h, w = args.height, args.width
    rgb_arrays = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in cameras]
    if args.depth_encoding == "32FC1":
        depth_arrays = [rng.uniform(0.3, 8.0, (h, w)).astype("<f4") for _ in cameras]
    else:
        depth_arrays = [rng.integers(0, 8000, (h, w)).astype("<u2") for _ in cameras]
    # message-like buffers (rclpy keeps uint8[] as array.array)
    rgb_buffers = [array.array("B", a.tobytes()) for a in rgb_arrays]
    depth_buffers = [array.array("B", a.tobytes()) for a in depth_arrays]
    itemsize = depth_arrays[0].itemsize

    def frame():
        rgb = [SourceImage.from_buffer("rgb", "rgb8", w, h, w * 3, b) for b in rgb_buffers]
        depth = [SourceImage.from_buffer("depth", args.depth_encoding, w, h, w * itemsize, b)
                 for b in depth_buffers]
        return maps.assemble(rgb, depth)

    timing = _median_ms(frame, args.repeats)
    print(f"{args.cameras} x {w}x{h} RGB-D ({args.depth_encoding}, hfov {args.hfov_deg:g} deg) -> "
          f"{args.views} x {args.size}x{args.size}, rgb_supersample {args.rgb_supersample}, "
          f"fill {args.fill}")
    print(f"coverage per view: {' '.join(f'{c:.3f}' for c in maps.coverage)} "
          f"(mean {maps.coverage.mean():.3f})")
    print(f"build_maps: {build_ms:.1f} ms (once per calibration)")
    print(f"assemble: {timing}")

    try:
        from sensor_msgs.msg import Image

        from difnav_policy.nodes.panorama_assembler_node import PanoramaAssemblerNode
    except ImportError as error:
        print(f"(no rclpy messages: {error}; message conversion not timed)")
        return 0

    def image(buffer, encoding, step):
        msg = Image(height=h, width=w, encoding=encoding, is_bigendian=0, step=step)
        msg.data = buffer
        return msg

    rgb_msgs = [image(b, "rgb8", w * 3) for b in rgb_buffers]
    depth_msgs = [image(b, args.depth_encoding, w * itemsize) for b in depth_buffers]

    class _View:  # the node's message builder needs only these two attributes
        def __init__(self):
            self.view, self.frame_id = view, "base_link"

    builder = _View()

    def frame_with_messages():
        rgb = [SourceImage.from_message(m, "rgb") for m in rgb_msgs]
        depth = [SourceImage.from_message(m, "depth") for m in depth_msgs]
        rgb_views, depth_views, _ = maps.assemble(rgb, depth)
        return PanoramaAssemblerNode._panorama(builder, 0, rgb_views, depth_views)

    timing = _median_ms(frame_with_messages, args.repeats)
    print(f"with messages (Image in, Panorama out): {timing}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
