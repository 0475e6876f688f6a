"""Held-out measures during training: teacher-forced loss and the policy's waypoint against the
expert's on bags the model never trains on (for example val_seen expert demonstrations), and the
learning-curve picture.

- loss: L = L_WP + lambda L_dist with fixed diffusion noise, so two evaluations differ only by
  the weights;
- angle_deg: mean absolute angle between the sampled waypoint (the executed sample) and the
  expert's, over decisions where the expert moves;
- distance_mae_m: mean absolute error of the distance head in metres (within distance_norm_m);
- stop_accuracy: the stop decision against the expert's stop label.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from ..data.features import PackedSamples


class HeldOutValidation:
    def __init__(self, packed: PackedSamples, batch_size: int = 64, max_samples: int = 512, seed: int = 0):
        if len(packed) == 0:
            raise ValueError("held-out validation needs at least one sample")
        count = min(len(packed), int(max_samples))
        picks = torch.randperm(len(packed), generator=torch.Generator().manual_seed(seed))[:count]
        self.batches = [packed.batch(picks[i:i + batch_size]) for i in range(0, count, batch_size)]
        self.seed = seed

    @torch.no_grad()
    def measure(self, policy) -> dict[str, float]:
        was_training = policy.training
        policy.eval()
        losses, weights, angles, errors, stops = [], [], [], [], []
        generator = torch.Generator(device="cpu")
        try:
            for k, batch in enumerate(self.batches):
                generator.manual_seed(self.seed + k)
                out = policy.compute_loss(batch, generator=generator)
                n = batch["action"].shape[0]
                losses.append(float(out["loss"]) * n)
                weights.append(n)
                generator.manual_seed(self.seed + 1000 + k)
                act = policy.act(batch, num_samples=4, generator=generator)
                chosen = act.chosen[:, 0].cpu().numpy()
                expert = batch["action"][:, 0].numpy()
                moving = ~batch["stop"].numpy() & (np.linalg.norm(expert, axis=1) > 1e-3)
                diff = np.arctan2(chosen[:, 1], chosen[:, 0]) - np.arctan2(expert[:, 1], expert[:, 0])
                angles.extend(np.abs(np.remainder(diff + math.pi, 2 * math.pi) - math.pi)[moving].tolist())
                norm = policy.config.distance_norm_m
                truth = np.clip(batch["distance"].numpy(), 0.0, norm)
                predicted = act.predicted_distance.cpu().numpy()
                if np.all(np.isfinite(predicted)):
                    errors.extend(np.abs(predicted - truth).tolist())
                stops.extend((act.stop.cpu().numpy() == batch["stop"].numpy()).tolist())
        finally:
            policy.train(was_training)
        return {"val_loss": sum(losses) / sum(weights),
                "val_angle_deg": math.degrees(float(np.mean(angles))) if angles else math.nan,
                "val_distance_mae_m": float(np.mean(errors)) if errors else math.nan,
                "val_stop_accuracy": float(np.mean(stops))}


def plot_learning_curves(history: list[dict], out_png: Path, title: str = "") -> Path | None:
    """Training loss and the held-out measures against the step, one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = [(h["step"], h["loss"]) for h in history if "loss" in h]
    held = [h for h in history if "val_loss" in h]
    if not train:
        return None
    panels = [("loss", "training loss (batch)", train)]
    for key, label in (("val_loss", "held-out loss"), ("val_angle_deg", "held-out waypoint angle error [deg]"),
                       ("val_distance_mae_m", "held-out distance error [m]")):
        points = [(h["step"], h[key]) for h in held if math.isfinite(h.get(key, math.nan))]
        if points:
            panels.append((key, label, points))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (_, label, points) in zip(axes[0], panels):
        steps, values = zip(*points)
        ax.plot(steps, values, marker="." if len(points) < 60 else None)
        ax.set_xlabel("step")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=9)
    from difnav_sim.visualization import save_figure

    return save_figure(fig, out_png)
