"""Held-out measures during training: teacher-forced loss and the policy's waypoint against the
expert's on bags the model never trains on (for example val_seen expert demonstrations), and the
learning-curve picture.

- loss: L = L_WP + lambda L_dist with fixed diffusion noise, so two evaluations differ only by
  the weights;
- angle_deg: mean absolute angle between the sampled waypoint (the executed sample) and the
  expert's, over decisions where the expert moves;
- distance_mae_m: mean absolute error of the distance head in metres (within distance_norm_m);
- stop_accuracy: the stop decision against the expert's stop label;
- angle_<kind>_deg: the angle error by decision kind (see decision_kinds): the first decision,
  a turn, straight on.

Language grounding: measure(policy, shuffle_instructions=True) gives each sample another
sample's instruction. A policy that follows the instruction gets worse; one whose waypoints do
not change has learnt the route from the panorama and the history alone (`python -m
difnav_policy.cli.validation --checkpoint C --bags DIR` prints both side by side).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from ..data.features import PackedSamples
from ..data.samples import DECISION_KINDS, angle_error, decision_kinds
from ..history import GOAL_SCALE_M


def shuffled_instructions(batch: dict[str, torch.Tensor], shift: int = 1) -> dict[str, torch.Tensor]:
    """The batch with every sample's instruction taken from the sample `shift` places on."""
    order = torch.roll(torch.arange(batch["instr_tokens"].shape[0]), shift)
    return dict(batch, instr_tokens=batch["instr_tokens"][order], instr_mask=batch["instr_mask"][order])


class HeldOutValidation:
    def __init__(self, packed: PackedSamples, batch_size: int = 64, max_samples: int = 512, seed: int = 0):
        if len(packed) == 0:
            raise ValueError("held-out validation needs at least one sample")
        count = min(len(packed), int(max_samples))
        picks = torch.randperm(len(packed), generator=torch.Generator().manual_seed(seed))[:count]
        self.batches = [packed.batch(picks[i:i + batch_size]) for i in range(0, count, batch_size)]
        self.seed = seed

    @torch.no_grad()
    def measure(self, policy, shuffle_instructions: bool = False) -> dict[str, float]:
        was_training = policy.training
        policy.eval()
        losses, weights, angles, errors, stops, kinds, bearings, bearing_kinds = [], [], [], [], [], [], [], []
        goal_errors = []
        generator = torch.Generator(device="cpu")
        try:
            for k, batch in enumerate(self.batches):
                if shuffle_instructions:
                    batch = shuffled_instructions(batch, shift=1 + k % max(1, batch["action"].shape[0] - 1))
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
                angles.extend(angle_error(diff)[moving].tolist())
                kinds.extend(decision_kinds(batch)[moving].tolist())
                norm = policy.config.distance_norm_m
                truth = np.clip(batch["distance"].numpy(), 0.0, norm)
                predicted = act.predicted_distance.cpu().numpy()
                if np.all(np.isfinite(predicted)):
                    errors.extend(np.abs(predicted - truth).tolist())
                stops.extend((act.stop.cpu().numpy() == batch["stop"].numpy()).tolist())
                if policy.goal_head is not None:
                    predicted_goal = policy.goal_head(policy.state_encoder.encode(policy._to_device(batch)))
                    target = batch[policy.goal_head.target_key]
                    bearings.extend(policy.goal_head.bearing_error_deg(predicted_goal, target).tolist())
                    goal_errors.extend((GOAL_SCALE_M * (predicted_goal[:, 2].clamp(0.0, 1.0)
                                                        - policy.goal_head.distance_target(target))).abs().tolist())
                    bearing_kinds.extend(decision_kinds(batch).tolist())
        finally:
            policy.train(was_training)
        angles_arr, kinds_arr = np.asarray(angles), np.asarray(kinds)
        out = {"val_loss": sum(losses) / sum(weights),
               "val_angle_deg": math.degrees(float(np.mean(angles_arr))) if angles else math.nan,
               "val_distance_mae_m": float(np.mean(errors)) if errors else math.nan,
               "val_stop_accuracy": float(np.mean(stops))}
        if bearings:  # the auxiliary goal head's bearing error (NaN: goal too close for a bearing)
            out["val_goal_bearing_deg"] = float(np.nanmean(bearings))
            out["val_goal_distance_mae_m"] = float(np.mean(goal_errors))
            bearing_arr, bearing_kind_arr = np.asarray(bearings), np.asarray(bearing_kinds)
            for kind in DECISION_KINDS:
                picked = bearing_arr[(bearing_kind_arr == kind) & np.isfinite(bearing_arr)]
                out[f"val_goal_bearing_{kind}_deg"] = float(np.mean(picked)) if len(picked) else math.nan
        for kind in DECISION_KINDS:
            picked = angles_arr[kinds_arr == kind] if angles else angles_arr
            out[f"val_angle_{kind}_deg"] = math.degrees(float(np.mean(picked))) if len(picked) else math.nan
            out[f"val_count_{kind}"] = int(len(picked))
        return out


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
                       ("val_distance_mae_m", "held-out distance error [m]"),
                       ("val_goal_bearing_deg", "held-out goal head bearing error [deg]"),
                       ("val_goal_distance_mae_m", "held-out goal head distance error [m]")):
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


def grounding_table(policy, packed: PackedSamples, max_samples: int = 4096, seed: int = 0) -> str:
    """Markdown: held-out waypoint angle error by decision kind, with the true instructions and
    with shuffled ones. The gap is what the instruction is worth to the policy."""
    validation = HeldOutValidation(packed, max_samples=max_samples, seed=seed)
    true, shuffled = validation.measure(policy), validation.measure(policy, shuffle_instructions=True)
    lines = ["| decisions | count | angle error, true instruction [deg] | shuffled instruction [deg] |",
             "|---|---:|---:|---:|"]
    for kind in (*DECISION_KINDS, None):
        key = f"val_angle_{kind}_deg" if kind else "val_angle_deg"
        count = true[f"val_count_{kind}"] if kind else sum(true[f"val_count_{k}"] for k in DECISION_KINDS)
        lines.append(f"| {kind or 'all'} | {count} | {true[key]:.1f} | {shuffled[key]:.1f} |")
    lines.append(f"| distance head MAE [m] | | {true['val_distance_mae_m']:.2f} | {shuffled['val_distance_mae_m']:.2f} |")
    if "val_goal_bearing_deg" in true:
        for kind in (*DECISION_KINDS, None):
            key = f"val_goal_bearing_{kind}_deg" if kind else "val_goal_bearing_deg"
            lines.append(f"| goal head bearing error, {kind or 'all'} [deg] | | {true[key]:.1f} | "
                         f"{shuffled[key]:.1f} |")
        lines.append(f"| goal head distance MAE [m] | | {true['val_goal_distance_mae_m']:.2f} | "
                     f"{shuffled['val_goal_distance_mae_m']:.2f} |")
    return "\n".join(lines)
