"""Copy a trained checkpoint into the package as the bundled default, without its trainer state.

    python scripts/bundle_checkpoint.py RUN_DIR/final.pt [--stop-threshold T] [--num-samples N]
        [--description TEXT] [--fp16] [--out PATH]

The trainer state (raw weights, optimizer, scheduler, EMA) is what makes `train --resume`
possible and is 4-5 times the model's size; the bundled copy keeps the EMA weights, config,
action stats and versions only. Writes ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt.
--stop-threshold writes a stop threshold chosen on a held-out part of train into the config
(`in_process eval --stop-threshold` measures one without re-bundling); --num-samples the
diffusion samples per decision that the navigator draws by default (`--num-samples` of the
evaluations measures them); --description the text the navigator logs when it loads the
checkpoint (stored as extra["description"]). The bundled copy must load in the product: a
checkpoint that uses a research lever is refused (difnav_policy.legacy_config). --fp16 stores
the floating-point weights in half precision (half the file; loading casts them back to float32,
so the policy computes in float32 as before, on weights rounded to about 1e-3 relative).
"""

import argparse
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("source", help="a checkpoint written by train")
    parser.add_argument("--stop-threshold", type=float, default=None,
                        help="the config's stop_threshold (normalised distance, stop_mode 'distance')")
    parser.add_argument("--num-samples", type=int, default=None,
                        help="the config's num_samples (samples per decision; the medoid is executed)")
    parser.add_argument("--out", type=Path, default=TARGET, help="where to write (default: the bundled default)")
    parser.add_argument("--description", default="DifNav bundled default (trained on the procedural datasets)")
    parser.add_argument("--fp16", action="store_true", help="store the floating-point weights as float16")
    args = parser.parse_args(argv)
    payload = torch.load(args.source, map_location="cpu", weights_only=True)
    extra = dict(payload.get("extra") or {})
    extra.pop("train_state", None)
    extra["description"] = args.description
    extra["source"] = str(Path(args.source).name)
    payload["extra"] = extra
    if args.stop_threshold is not None:
        config = dict(payload["config"])
        if config.get("stop_mode", "distance") != "distance" or not 0.0 < args.stop_threshold < 1.0:
            parser.error(f"--stop-threshold needs stop_mode 'distance' and a value in (0, 1), got "
                         f"{args.stop_threshold} for stop_mode {config.get('stop_mode')!r}")
        config["stop_threshold"] = float(args.stop_threshold)
        payload["config"] = config
    if args.num_samples is not None:
        if args.num_samples < 1:
            parser.error(f"--num-samples must be >= 1, got {args.num_samples}")
        payload["config"] = {**payload["config"], "num_samples": int(args.num_samples)}
    from difnav_policy.model.config import DifNavConfig

    try:
        DifNavConfig.from_stored(payload["config"])
    except ValueError as error:
        parser.error(f"{args.source}: {error}")
    if args.fp16:
        payload["state_dict"] = {k: v.half() if v.is_floating_point() else v for k, v in payload["state_dict"].items()}
        extra["stored_dtype"] = "float16"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, args.out)
    print(f"{args.out} ({args.out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
