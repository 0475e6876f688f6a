"""Copy a trained checkpoint into the package as the bundled default, without its trainer state.

    python scripts/bundle_checkpoint.py RUN_DIR/final.pt

The trainer state (raw weights, optimizer, scheduler, EMA) is what makes `train --resume`
possible and is 4-5 times the model's size; the bundled copy keeps the EMA weights, config,
action stats and versions only. Writes ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt.
"""

import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt"


def main(source: str) -> int:
    payload = torch.load(source, map_location="cpu", weights_only=True)
    extra = dict(payload.get("extra") or {})
    extra.pop("train_state", None)
    extra["description"] = "DifNav bundled default (BC + DAgger on the procedural default dataset)"
    extra["source"] = str(Path(source).name)
    payload["extra"] = extra
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, TARGET)
    print(f"{TARGET} ({TARGET.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
