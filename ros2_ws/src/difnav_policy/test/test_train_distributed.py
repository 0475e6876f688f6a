"""train under torchrun on CPU (gloo, 2 ranks): the ranks train disjoint shards whose union at every
step is the one-process batch, the losses match one process at the same global batch, and only
rank 0 writes files.

The policy has the regression action head and no dropout, so that its loss is a deterministic
function of the weights and the batch: the diffusion head's loss draws its noise and timesteps
from each rank's own generator (seed + rank), which no single process reproduces, so its loss
differs from one process's by the noise (by up to 0.5 at a step on these batches) and could
only be compared loosely. Everything distributed (DistributedSampler shards, DDP's gradient averaging,
the all-reduced loss log, rank 0's checkpoint) is the same for either head.

Both runs use the same seed, 40 samples and 5 steps of 2 x 4 against 1 x 8 samples, i.e. one epoch,
in which the DistributedSampler's permutation (seeded seed + epoch) is the one-process order
(seeded seed): rank r takes positions r, r+2, ... so at step k the two ranks' batches together
are the one-process batch k. The losses then agree up to float rounding: DDP averages the two
half-batch gradients by an all-reduce, one process takes the mean over the whole batch, and the
sums differ in order (measured: at most 1.2e-7 relative over the 5 steps). A tolerance of 1e-4 relative leaves room for
AdamW carrying such differences over 5 steps, while a shard or averaging error shows at once
(rank 0's own half-batch loss, which the log held before it was all-reduced, was 9 % off at
step 1).
"""

import json
import math
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from difnav_policy.checkpoint import load_checkpoint
from difnav_policy.cli.train import main
from difnav_policy.data.bags import write_episode_record
from difnav_policy.data.features import PackedSamples
from difnav_policy.data.records import DecisionRecord, EpisodeRecord
from difnav_policy.data.training_data import load_training_data
from difnav_policy.model import DifNavConfig

EPISODES, DECISIONS = 8, 5  # 40 samples
SEED, STEPS, PER_RANK = 3, 5, 4
TURNS = (-0.6, 0.0, 0.6)
TORCHRUN = shutil.which("torchrun")

# Runs train's command line in one rank and writes, outside the run's output, the sample indices
# this rank's DistributedSampler gave it (in order).
RECORDER = textwrap.dedent("""\
    import json, sys
    import torch.utils.data as tud

    seen, iterate = [], tud.DistributedSampler.__iter__

    def recording(self):
        for index in iterate(self):
            seen.append(int(index))
            yield index

    tud.DistributedSampler.__iter__ = recording
    from difnav_policy.cli.train import main

    try:
        code = main(sys.argv[2:])
    finally:
        with open(sys.argv[1], "w") as f:
            json.dump(seen, f)
    raise SystemExit(code)
""")


def episode(index, rng):
    """A walk whose every turn is written into the panorama's red channel."""
    out, (x, y, yaw) = [], (0.0, 0.0, 0.0)
    for step in range(DECISIONS):
        turn = TURNS[int(rng.integers(3))]
        rgb = np.zeros((12, 16, 16, 3), np.uint8)
        rgb[..., 0] = int(127 + 180 * turn)
        rgb[..., 1] = rng.integers(0, 256)
        waypoint = np.array([x + 0.5 * math.cos(yaw + turn), y + 0.5 * math.sin(yaw + turn), 0.0])
        out.append(DecisionRecord(
            step=step, rgb=rgb, depth=np.full((12, 16, 16), 2.0 + step, np.float32),
            headings=(np.arange(12) * np.pi / 6).astype(np.float32), pose=(x, y, 0.0, yaw), label_valid=True,
            expert_waypoint=waypoint, expert_stop=step == DECISIONS - 1,
            expert_geodesic_distance=3.0 - 0.5 * step, expert_executed=True, executed_waypoint=waypoint,
            executed_stop=False, policy_waypoint=waypoint, policy_stop=False, policy_predicted_distance=0.0))
        x, y, yaw = waypoint[0], waypoint[1], yaw + turn
    return EpisodeRecord(episode_id=str(index), instruction=f"walk number {index}", decisions=out)


@pytest.fixture(autouse=True)
def restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.mark.skipif(TORCHRUN is None, reason="torchrun is not installed")
def test_two_ranks_train_disjoint_shards_like_one_process_and_only_rank_0_writes(tmp_path):
    rng = np.random.default_rng(0)
    for i in range(EPISODES):
        write_episode_record(tmp_path / "bags" / f"ep{i}", episode(i, rng))
    config = DifNavConfig.preset(
        "cpu", rgb_input_size=32, depth_input_size=32, hidden_size=64, num_heads=4, down_dims=(32, 64, 128),
        diffusion_step_embed_dim=32, depth_cnn_channels=(8, 16, 32, 32), distance_mlp=(32, 16),
        instruction_layers=1, cross_modal_layers=1, panorama_layers=1, dropout=0.0, action_head="regression")
    (tmp_path / "config.json").write_text(json.dumps(config.to_dict()))
    cache = tmp_path / "cache"
    common = ["--bags", str(tmp_path / "bags"), "--config", str(tmp_path / "config.json"), "--steps", str(STEPS),
              "--lr", "1e-3", "--warmup-steps", "0", "--seed", str(SEED), "--device", "cpu", "--num-threads", "1",
              "--cache-dir", str(cache), "--log-every", "1", "--checkpoint-every", "0", "--no-progress"]

    # One process at the global batch (it also fills the feature cache, which the ranks then only read).
    single = tmp_path / "single" / "ckpt.pt"
    assert main([*common, "--batch-size", str(2 * PER_RANK), "--out", str(single)]) == 0
    cached = sorted(cache.rglob("*"))

    # Two ranks at half the batch each, every rank with its own --out: rank 1's must stay unwritten.
    (tmp_path / "recorder.py").write_text(RECORDER)
    (tmp_path / "shards").mkdir()
    ranks = tmp_path / "ranks"
    run = subprocess.run(
        [TORCHRUN, "--standalone", "--nproc_per_node", "2", "--no-python", "sh", "-c",
         f'exec "{sys.executable}" "{tmp_path}/recorder.py" "{tmp_path}/shards/rank$RANK.json" "$@" '
         f'--out "{ranks}/rank$RANK/ckpt.pt"', "train", *common, "--batch-size", str(PER_RANK)],
        capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]

    # Only rank 0 wrote: its checkpoint, log and curves; nothing of rank 1, nor a feature cache file.
    assert not (ranks / "rank1").exists()
    assert sorted(p.name for p in (ranks / "rank0").iterdir()) == ["ckpt.curves.png", "ckpt.log.json", "ckpt.pt"]
    assert sorted(cache.rglob("*")) == cached
    assert run.stdout.count("trained 5 steps") == 1

    # Disjoint shards, one epoch between them; at every step the two batches are the one-process batch
    # (train's single-process order: a permutation seeded with the seed).
    shards = [json.loads((tmp_path / "shards" / f"rank{r}.json").read_text()) for r in (0, 1)]
    n = EPISODES * DECISIONS
    assert [len(s) for s in shards] == [STEPS * PER_RANK] * 2
    assert not set(shards[0]) & set(shards[1]) and sorted(shards[0] + shards[1]) == list(range(n))
    order = torch.randperm(n, generator=torch.Generator().manual_seed(SEED)).tolist()
    for k in range(STEPS):
        step_batch = shards[0][k * PER_RANK:(k + 1) * PER_RANK] + shards[1][k * PER_RANK:(k + 1) * PER_RANK]
        assert sorted(step_batch) == sorted(order[2 * PER_RANK * k:2 * PER_RANK * (k + 1)])

    # The logged losses (the global batch's under torchrun) step by step.
    logs = [json.loads(p.with_name("ckpt.log.json").read_text()) for p in (single, ranks / "rank0" / "ckpt.pt")]
    assert [log["world_size"] for log in logs] == [1, 2]
    one, two = (log["losses"] for log in logs)
    assert [e["step"] for e in one] == [e["step"] for e in two] == list(range(1, STEPS + 1))
    for a, b in zip(one, two):
        for key in ("loss", "diffusion", "distance"):
            assert b[key] == pytest.approx(a[key], rel=1e-4), (a["step"], key, a[key], b[key])

    # The loss after the N-th step: both checkpoints on all 40 samples.
    after = []
    for path in (single, ranks / "rank0" / "ckpt.pt"):
        policy, _ = load_checkpoint(path)
        data = load_training_data(policy, [tmp_path / "bags"], cache)
        with torch.no_grad():
            after.append(float(policy.eval().compute_loss(PackedSamples(data.dataset).batch(torch.arange(n)))["loss"]))
    assert after[1] == pytest.approx(after[0], rel=1e-4)
    assert after[0] < one[0]["loss"]  # it trained
