"""In-process rollouts: the expert's episodes succeed and become readable episode bags, DART
noise changes the executed waypoint but not the label, and the command line."""

import json
import math

import numpy as np
import pytest
import torch

from difnav_policy.data.bags import read_episode_bag
from difnav_policy.evaluation.in_process import InProcessRollout, RolloutOptions, write_bag
from difnav_policy.history import goal_vector
from difnav_policy.model.config import DifNavConfig
from difnav_policy.model.policy import DifNavPolicy


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    from difnav_sim.tasks.dataset import make_dataset
    from difnav_sim.tasks.env import VLNCEEnv

    out = tmp_path_factory.mktemp("dataset")
    make_dataset(out, categories=["open_area"], scenes_per_category=1, episodes_per_scene=2,
                 val_episodes_per_scene=1, unseen_scenes_per_category=1, instructions_per_route=1,
                 seed=3, min_distance=3.0, max_distance=6.0, progress=False)
    return VLNCEEnv(out, split="train", width=16, height=16, max_steps=40)


def test_expert_episodes_succeed_and_are_bags(env, tmp_path):
    rollout = InProcessRollout(env, None, RolloutOptions(alpha=1.0, record=True))
    outcome = rollout.run(env.episode_ids[0])
    assert outcome.result["success"] and outcome.result["end_reason"] == "stop"
    record = read_episode_bag(write_bag(outcome, tmp_path))
    assert record.complete and len(record.decisions) == outcome.decisions
    assert record.decisions[-1].expert_stop and all(d.expert_executed for d in record.decisions)
    assert record.decisions[0].rgb.shape == (12, 16, 16, 3)


def test_dart_noise_moves_the_executed_waypoint_not_the_label(env):
    rollout = InProcessRollout(env, None, RolloutOptions(alpha=1.0, record=True, dart_noise_deg=30.0))
    outcome = rollout.run(env.episode_ids[0])
    moves = [d for d in outcome.record.decisions if not d.expert_stop]
    assert any(np.linalg.norm(d.executed_waypoint[:2] - d.expert_waypoint[:2]) > 0.05 for d in moves)
    for d in moves:  # the same distance from the agent: only turned
        here = np.asarray(d.pose[:2])
        assert np.linalg.norm(d.executed_waypoint[:2] - here) == pytest.approx(
            np.linalg.norm(d.expert_waypoint[:2] - here), abs=1e-6)


def test_a_policy_without_an_expert_share_needs_an_agent(env):
    with pytest.raises(ValueError, match="alpha must be 1"):
        InProcessRollout(env, None, RolloutOptions(alpha=0.5))


def test_goal_vector_is_in_the_agent_frame():
    forward, left, distance = goal_vector((0.0, 3.0, 0.0), (0.0, 0.0, 0.0, math.pi / 2))
    assert forward == pytest.approx(0.3) and left == pytest.approx(0.0, abs=1e-9)
    assert distance == pytest.approx(0.3)
    assert goal_vector((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))[:2] == pytest.approx([-0.1, 0.0])


def test_the_command_line_evaluates_and_collects(env, tmp_path):
    from difnav_policy.checkpoint import save_checkpoint
    from difnav_policy.cli.in_process import main

    config = DifNavConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                          hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                          distance_mlp=(16,))
    policy = DifNavPolicy(config)
    policy.fit_action_stats(torch.tensor([[[0.5, 0.3]], [[-0.2, -0.4]]]))
    checkpoint = save_checkpoint(tmp_path / "tiny.pt", policy, {})
    dataset = env._root
    assert main(["eval", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
                 "--episodes", "1", "--plots", "1", "--out", str(tmp_path / "eval")]) == 0
    assert (tmp_path / "eval" / "summary.md").read_text().count("|") > 10
    assert len(list((tmp_path / "eval").glob("episode_*.png"))) == 1
    assert main(["collect", "--dataset", str(dataset), "--split", "train", "--episodes", "2",
                 "--dart-noise-deg", "10", "--out", str(tmp_path / "bags")]) == 0
    assert len(list((tmp_path / "bags").glob("episode_*"))) == 2
    # an interrupted collection resumes: complete bags stay, a bag cut off runs again
    first, second = sorted((tmp_path / "bags").glob("episode_*"))
    (second / "metadata.yaml").unlink()
    stamp = first.stat().st_mtime_ns
    for _ in range(2):  # the second time every bag is complete and nothing runs
        assert main(["collect", "--dataset", str(dataset), "--split", "train", "--episodes", "2", "--resume",
                     "--out", str(tmp_path / "bags")]) == 0
        assert len([b for b in (tmp_path / "bags").glob("episode_*") if (b / "metadata.yaml").exists()]) == 2
    assert first.stat().st_mtime_ns == stamp
    with pytest.raises(SystemExit):
        main(["eval", "--dataset", str(dataset), "--split", "train", "--resume", "--out", str(tmp_path / "e")])
    # a stop threshold of 0.999 stops at the first decision (no step taken)
    assert main(["eval", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
                 "--episodes", "1", "--plots", "0", "--stop-threshold", "0.999",
                 "--out", str(tmp_path / "eval_stop")]) == 0
    rows = json.loads((tmp_path / "eval_stop" / "episodes.json").read_text())
    rows = rows["episodes"] if isinstance(rows, dict) else rows
    assert rows[0]["steps"] == 0 and rows[0]["end_reason"] == "stop"
    with pytest.raises(SystemExit):
        main(["eval", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
              "--episodes", "1", "--stop-threshold", "1.5", "--out", str(tmp_path / "eval_bad")])
    # never-stop collection for DAgger, cut at --max-steps; the trace of an eval
    assert main(["collect", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
                 "--episodes", "1", "--alpha", "0", "--never-stop", "--max-steps", "5",
                 "--out", str(tmp_path / "never_stop_bags")]) == 0
    record = read_episode_bag(next((tmp_path / "never_stop_bags").glob("episode_*")))
    assert len(record.decisions) == 5 and record.result["end_reason"] == "max_steps"
    assert main(["eval", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
                 "--episodes", "1", "--plots", "0", "--never-stop", "--trace", "--max-steps", "4",
                 "--out", str(tmp_path / "traced")]) == 0
    traces = json.loads((tmp_path / "traced" / "stop_traces.json").read_text())
    assert len(traces["episodes"][0]["decisions"]) == 4 and traces["options"]["never_stop"]
    with pytest.raises(SystemExit):
        main(["eval", "--checkpoint", str(checkpoint), "--dataset", str(dataset), "--split", "train",
              "--episodes", "1", "--max-steps", "0", "--out", str(tmp_path / "eval_bad")])


def test_the_command_line_runs_listed_episode_ids(env, tmp_path):
    from difnav_policy.cli.in_process import main

    from difnav_sim.tasks.episode import load_r2r

    from difnav_policy.episodes import dataset_split_file

    dataset = env._root
    ids = tmp_path / "ids.txt"
    last = list(load_r2r(dataset_split_file(dataset, "train")))[-1].episode_id
    ids.write_text(f"{last}\n")
    assert main(["collect", "--dataset", str(dataset), "--split", "train", "--episode-ids", str(ids),
                 "--out", str(tmp_path / "bags")]) == 0
    bags = list((tmp_path / "bags").glob("episode_*"))
    assert len(bags) == 1 and read_episode_bag(bags[0]).episode_id == str(last)
    ids.write_text("no-such-episode\n")
    with pytest.raises(SystemExit):
        main(["collect", "--dataset", str(dataset), "--split", "train", "--episode-ids", str(ids),
              "--out", str(tmp_path / "bags2")])
    with pytest.raises(SystemExit):
        main(["collect", "--dataset", str(dataset), "--split", "train", "--episode-ids",
              str(tmp_path / "missing.txt"), "--out", str(tmp_path / "bags3")])
