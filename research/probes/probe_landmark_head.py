"""How well a landmark goal head (goal_head_kind=landmark_pointer) sees the named landmark,
teacher-forced on bags, against the true targets from the dataset's scenes (research.landmarks).

    python -m research.probes.probe_landmark_head CHECKPOINT --bags DIR [DIR ...] --dataset data/big

Prints: the AUROC of "in sight" from the head's probability of a view; of "in sight within 2 m"
and of "the goal within 3 m" (the expert's geodesic distance) from the distance the head
reports; the share of in-sight decisions where the most likely view is the landmark's (and
within one view of it); the distance error of the landmark's own view. The landmark experiment
(research/recipes/recipe_landmark.sh) used it on the held-out demonstrations and on R1's
never-stop rollouts of the same routes.
"""

import argparse
import sys

import numpy as np
import torch
from sklearn.metrics import roc_auc_score

from difnav_policy.data.features import PackedSamples
from difnav_policy.history import GOAL_SCALE_M
from research.extension import load_research_checkpoint
from research.extension.goal_pointers import LandmarkPointerHead, nearest_view
from research.extension.train import load_research_training_data


@torch.no_grad()
def probe(policy, packed: PackedSamples, batch_size: int = 256) -> dict[str, float]:
    probs, views, targets, distances, goal = [], [], [], [], []
    for start in range(0, len(packed), batch_size):
        batch = packed.batch(torch.arange(start, min(start + batch_size, len(packed))))
        encoded = policy.state_encoder.encode(batch)
        logits, _, distance = policy.goal_head.choices(encoded)
        landmark = batch["landmark"]
        truth = torch.atan2(landmark[:, 1], landmark[:, 0])
        views.append(nearest_view(encoded.headings, truth))
        probs.append(logits.softmax(dim=-1))
        targets.append(landmark)
        distances.append(distance)
        goal.append(batch["distance"])
    p, view, landmark, distance, goal = map(torch.cat, (probs, views, targets, distances, goal))
    seen = landmark[:, 3] > 0.5
    reported = ((p[:, :-1] * distance).sum(-1) + p[:, -1]) * GOAL_SCALE_M
    near = seen & (landmark[:, 2] * GOAL_SCALE_M < 2.0)
    best = p[:, :-1].argmax(dim=1)
    apart = (best - view) % (p.shape[1] - 1)  # views between the chosen and the true one, one way round
    rows = torch.arange(len(view))
    return {"decisions": len(seen), "in sight": int(seen.sum()),
            "AUROC in sight": roc_auc_score(seen.numpy(), 1 - p[:, -1].numpy()),
            "AUROC in sight within 2 m": roc_auc_score(near.numpy(), -reported.numpy()),
            "AUROC goal within 3 m": roc_auc_score((goal < 3.0).numpy(), -reported.numpy()),
            "right view": float((best[seen] == view[seen]).float().mean()),
            "within one view": float(np.isin(apart[seen].numpy(), (0, 1, p.shape[1] - 2)).mean()),
            "distance error in its view [m]": float((distance[rows, view] - landmark[:, 2]).abs()[seen].mean()
                                                    * GOAL_SCALE_M)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--bags", nargs="+", required=True)
    parser.add_argument("--dataset", nargs="+", required=True, help="the datasets the bags were recorded in")
    args = parser.parse_args(argv)
    policy, _ = load_research_checkpoint(args.checkpoint)
    if not isinstance(policy.goal_head, LandmarkPointerHead):
        parser.error(f"{args.checkpoint} has no landmark goal head (goal_head_kind {policy.config.goal_head_kind!r})")
    policy.eval()
    data = load_research_training_data(policy, args.bags, scene_dirs=args.dataset)
    for key, value in probe(policy, PackedSamples(data.dataset)).items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
