#!/usr/bin/env python3
"""Linear probe: can one view's cached RGB feature tell whether a scene object is in that view?

Trains a logistic regression from a view's frozen EfficientNet-Lite0 feature (the feature cache
of `python -m difnav_policy.cli.features`) to "object k lies within +-40 deg of the view's axis,
in the agent's room, closer than 8 m", for every object of the scenes of the training bags, and
prints the AUC per object on the held-out bags (a table and the mean). Occlusion is ignored, so
the labels are approximate. A high AUC means resolution and encoder are not what keeps the
policy from grounding object words (docs/experiments.md, P1).

    python -m research.probes.probe_views --train runs/q/bags/expert --test runs/q/bags/val_seen_expert \
        [--config ros2_ws/src/difnav_policy/config/bundled.json] [--dataset data/default]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from difnav_policy.model.policy import DifNavPolicy
from difnav_policy.data.training_data import load_training_data
from difnav_policy.model.config import load_config

VIEW_HALF_ANGLE_DEG = 40.0
MAX_RANGE_M = 8.0
LEVEL_TOLERANCE_M = 1.5


def inside(polygon, x: float, y: float) -> bool:
    """Even-odd rule point-in-polygon test."""
    result = False
    for (x1, y1), (x2, y2) in zip(polygon, polygon[1:] + polygon[:1]):
        if (y1 > y) != (y2 > y) and x < (x2 - x1) * (y - y1) / (y2 - y1) + x1:
            result = not result
    return result


def view_labels(data, scenes: dict, objects: list) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(features [N, D], labels [N, K], mask [N, K]: object k belongs to the view's scene)."""
    index = {(scene, obj): k for k, (scene, obj, _) in enumerate(objects)}
    features, labels, masks = [], [], []
    for record, feats in zip(data.records, data.features):
        scene = scenes[record.scene_id]
        for j, decision in enumerate(record.decisions):
            x, y, z, yaw = decision.pose
            room = next((r["id"] for r in scene["rooms"]
                         if inside(r["polygon"], x, y) and abs(r["floor_z"] - z) < LEVEL_TOLERANCE_M), None)
            rgb = feats.decision(j)["rgb"].float().numpy()
            for v, heading in enumerate(decision.headings):
                label = np.zeros(len(objects), np.float32)
                mask = np.zeros(len(objects), np.float32)
                for obj in scene["objects"]:
                    k = index[(record.scene_id, obj["id"])]
                    mask[k] = 1.0
                    dx, dy = obj["position"][0] - x, obj["position"][1] - y
                    off = (math.atan2(dy, dx) - yaw - float(heading) + math.pi) % (2 * math.pi) - math.pi
                    label[k] = float(obj["room"] == room and abs(off) < math.radians(VIEW_HALF_ANGLE_DEG)
                                     and math.hypot(dx, dy) < MAX_RANGE_M)
                features.append(rgb[v])
                labels.append(label)
                masks.append(mask)
    return torch.tensor(np.array(features)), torch.tensor(np.array(labels)), torch.tensor(np.array(masks))


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve (rank statistic); NaN without both classes."""
    positive = label > 0.5
    n1, n0 = int(positive.sum()), int((~positive).sum())
    if n1 == 0 or n0 == 0:
        return math.nan
    ranks = np.empty(len(score))
    ranks[np.argsort(score)] = np.arange(1, len(score) + 1)
    return float((ranks[positive].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", nargs="+", required=True, help="bag directories to fit the probe on")
    parser.add_argument("--test", nargs="+", required=True, help="held-out bag directories")
    parser.add_argument("--config", default="ros2_ws/src/difnav_policy/config/bundled.json")
    parser.add_argument("--dataset", type=Path, default=Path("data/default"), help="holds scenes/<id>/<id>.json")
    parser.add_argument("--epochs", type=int, default=30)
    args = parser.parse_args()
    torch.manual_seed(0)
    policy = DifNavPolicy(load_config(args.config))
    train, test = load_training_data(policy, args.train), load_training_data(policy, args.test)
    scene_ids = {r.scene_id for r in train.records + test.records}
    scenes = {s: json.loads((args.dataset / "scenes" / s / f"{s}.json").read_text()) for s in scene_ids}
    objects = sorted({(r.scene_id, o["id"], o["type"]) for r in train.records for o in scenes[r.scene_id]["objects"]})
    xt, yt, mt = view_labels(train, scenes, objects)
    xv, yv, mv = view_labels(test, scenes, objects)
    mean, std = xt.mean(0), xt.std(0) + 1e-6
    xt, xv = (xt - mean) / std, (xv - mean) / std
    probe = torch.nn.Linear(xt.shape[1], len(objects))
    optimiser = torch.optim.Adam(probe.parameters(), 1e-3, weight_decay=1e-4)
    for _ in range(args.epochs):
        for batch in torch.randperm(len(xt)).split(512):
            loss = torch.nn.functional.binary_cross_entropy_with_logits(probe(xt[batch]), yt[batch], reduction="none")
            loss = (loss * mt[batch]).sum() / mt[batch].sum()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    with torch.no_grad():
        score_train, score_test = probe(xt).numpy(), probe(xv).numpy()
    print("| scene | object | held-out views with it | train AUC | held-out AUC |\n|---|---|---:|---:|---:|")
    held_out = []
    for k, (scene, _, kind) in enumerate(objects):
        m_train, m_test = mt[:, k].numpy() > 0, mv[:, k].numpy() > 0
        if not m_test.any():
            continue
        a_train = auc(score_train[m_train, k], yt[m_train, k].numpy())
        a_test = auc(score_test[m_test, k], yv[m_test, k].numpy())
        held_out.append(a_test)
        print(f"| {scene} | {kind} | {int(yv[m_test, k].sum())} | {a_train:.2f} | {a_test:.2f} |")
    valid = [a for a in held_out if not math.isnan(a)]
    print(f"mean held-out AUC {np.mean(valid):.3f} over {len(valid)} objects "
          f"({len(xt)} training views, {len(xv)} held-out views)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
