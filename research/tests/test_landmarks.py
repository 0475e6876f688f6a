"""The goal landmark's targets from the dataset's scenes, the landmark pointer that learns them,
and the diagnosis controls that read the scenes (stated goal, perfect landmark detector)."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch
import trimesh

from difnav_policy.data.bags import write_episode_record
from difnav_policy.history import goal_vector
from difnav_sim.bench_navigation import box
from difnav_sim.scenes.scene import SceneAnnotations, SceneObject
from research.extension import ResearchConfig
from research.extension.goal_pointers import LandmarkPointerHead
from research.extension.train import load_research_training_data, train
from research.landmarks.targets import LANDMARK_DIM, attach_landmarks, attach_stated_goals

from research.tests.helpers import small_research_config, tiny_research_policy
from test_goal_head import fit_goal_head
from test_model import feature_batch
from test_train import episode

torch.set_num_threads(1)

FRIDGE = SceneObject(id="o0", type="fridge", colour=[200, 205, 210], room="r0",
                     position=[8.0, 5.0, 0.9], size=[0.7, 0.7, 1.8])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A dataset folder with one scene, "room": a 10 x 10 m room, a fridge at (8, 5) and a wall
    from (4.5, 0) to (5, 4)."""
    root = tmp_path_factory.mktemp("dataset")
    parts = [box((0, 0, -0.2), (10, 10, 0)), box((0, 0, 0), (0.1, 10, 2.5)), box((9.9, 0, 0), (10, 10, 2.5)),
             box((0, 0, 0), (10, 0.1, 2.5)), box((0, 9.9, 0), (10, 10, 2.5)), box((4.5, 0, 0), (5, 4, 2.5)),
             box((7.65, 4.65, 0), (8.35, 5.35, 1.8))]
    folder = root / "scenes" / "room"
    folder.mkdir(parents=True)
    trimesh.util.concatenate(parts).export(folder / "room.glb")
    (folder / "room.json").write_text(
        SceneAnnotations(scene_id="room", category="open_area", objects=[FRIDGE]).to_json())
    return root


def record_at(poses, goal, scene_id="room"):
    rec = episode(0, np.random.default_rng(0), decisions=len(poses))
    for d, pose in zip(rec.decisions, poses):
        d.pose = tuple(pose)
    return dataclasses.replace(rec, scene_id=scene_id, goal=np.asarray(goal, dtype=np.float64))


def test_targets_locate_the_named_fridge_where_it_is_in_sight(dataset):
    poses = [(2.0, 5.0, 0.0, 0.0), (2.0, 5.0, 0.0, math.pi / 2), (3.0, 1.0, 0.0, 0.0)]
    near_fridge = record_at(poses, [7.0, 5.0, 0.0])
    a_room = record_at(poses, [2.0, 2.0, 0.0])
    attach_landmarks([near_fridge, a_room], [dataset])
    rows = near_fridge.inputs["landmark"]
    assert rows.shape == (3, LANDMARK_DIM)
    # 6 m ahead, to the fridge's centre; 5.65 m to its box; facing +y it lies to the right
    assert rows[0].tolist() == pytest.approx([0.6, 0.0, 0.565, 1.0], abs=1e-6)
    assert rows[1, :2].tolist() == pytest.approx([0.0, -0.6], abs=1e-6) and rows[1, 3] == 1.0
    assert rows[2, 3] == 0.0  # behind the wall
    assert not a_room.inputs["landmark"].any()  # a goal that names only the room: no landmark


def test_a_scene_the_folders_lack_is_a_clear_error(dataset, tmp_path):
    with pytest.raises(ValueError, match="scene 'elsewhere' is in none of"):
        attach_landmarks([record_at([(2.0, 5.0, 0.0, 0.0)], [7.0, 5.0, 0.0], "elsewhere")], [dataset])
    with pytest.raises(ValueError, match="scene folders not found"):
        attach_landmarks([], [tmp_path / "missing"])
    with pytest.raises(ValueError, match="dataset folders"):
        attach_landmarks([], [])


def landmark_batch(b=2, seed=0):
    batch = feature_batch(b=b, seed=seed)
    # in sight 3 m ahead, and not in sight
    batch["landmark"] = torch.tensor([[0.3, 0.0, 0.3, 1.0], [0.0, 0.4, 0.4, 0.0]])[:b]
    return batch


@pytest.mark.parametrize("view_features", [False, True])
def test_the_pointer_learns_from_the_words_whether_and_where_the_landmark_is_in_sight(view_features):
    """The same images, two instructions: only the words tell that the named thing is the one
    ahead, or one that is not in sight."""
    torch.manual_seed(0)
    policy = tiny_research_policy(goal_auxiliary_weight=1.0, goal_head_kind="landmark_pointer",
                                  goal_head_view_features=view_features)
    assert isinstance(policy.goal_head, LandmarkPointerHead)
    assert (policy.goal_head.feature_proj is not None) == view_features
    batch = landmark_batch()
    for key in ("pano_rgb", "pano_depth", "history_geometry", "headings"):
        batch[key] = batch[key][:1].expand_as(batch[key]).clone()
    prediction = fit_goal_head(policy, batch)
    err = LandmarkPointerHead.bearing_error_deg(prediction, batch["landmark"])
    assert err[0].item() < 20.0 and math.isnan(err[1].item())
    # its distance: the landmark's in sight, 10 m (GOAL_SCALE_M) when it is not
    assert prediction[:, 2].tolist() == pytest.approx([0.3, 1.0], abs=0.1)
    assert LandmarkPointerHead.distance_target(batch["landmark"]).tolist() == pytest.approx([0.3, 1.0])
    if view_features:
        policy.zero_grad()
        policy.goal_head.loss(policy.state_encoder.encode(batch), batch["landmark"]).backward()
        assert policy.goal_head.feature_proj[1].weight.grad.abs().sum() > 0  # it reads the raw features
    with pytest.raises(ValueError, match="scene-dirs"):
        policy.compute_loss({k: v for k, v in batch.items() if k != "landmark"})
    with pytest.raises(ValueError, match="landmark must be"):
        policy.goal_head.loss(policy.state_encoder.encode(batch), batch["landmark"][:, :3])


def test_training_reads_the_targets_from_the_scene_folders(dataset, tmp_path):
    poses = [(2.0, 5.0, 0.0, 0.0), (3.0, 5.0, 0.0, 0.0), (4.0, 5.0, 0.0, 0.0), (3.0, 1.0, 0.0, 0.0)]
    bags = tmp_path / "bags"
    for i in range(2):
        write_episode_record(bags / f"ep{i}", record_at(poses, [7.0, 5.0, 0.0]))
    config = small_research_config(goal_auxiliary_weight=0.5, goal_head_kind="landmark_pointer")
    out = tmp_path / "landmark.pt"
    train(config, [bags], out, steps=2, batch_size=4, cache_dir=tmp_path / "cache", progress=False,
          val_bags=[bags], val_every=1, scene_dirs=(str(dataset),))
    log = json.loads(out.with_name("landmark.log.json").read_text())
    held = [h for h in log["losses"] if "val_loss" in h]
    assert held and all(0.0 <= h["val_goal_bearing_deg"] <= 180.0 for h in held)
    with pytest.raises(ValueError, match="dataset folders"):
        train(config, [bags], tmp_path / "no_scenes.pt", steps=1, batch_size=4, cache_dir=tmp_path / "cache",
              progress=False)
    assert ResearchConfig(goal_head_kind="landmark_pointer").goal_head_kind == "landmark_pointer"


def test_the_stated_goal_control_reads_the_named_point_from_the_scene_folders(dataset, tmp_path):
    """privileged_goal_point "stated": the state gets the fridge, not the goal beside it."""
    poses = [(2.0, 5.0, 0.0, 0.0), (3.0, 5.0, 0.0, 0.0), (4.0, 5.0, 0.0, 0.0), (3.0, 1.0, 0.0, 0.0)]
    near_fridge = record_at(poses, [7.0, 5.0, 0.0])
    attach_stated_goals([near_fridge], [dataset])
    rows = near_fridge.inputs["stated_goal"]
    assert rows.shape == (4, 3)
    assert rows[0].tolist() == pytest.approx(goal_vector([8.0, 5.0, 0.9], poses[0]))  # the fridge's centre
    with pytest.raises(ValueError, match="names no place"):  # the test scene has no rooms
        attach_stated_goals([record_at(poses, [2.0, 2.0, 0.0])], [dataset])
    bags = tmp_path / "bags"
    for i in range(2):
        write_episode_record(bags / f"ep{i}", near_fridge)
    config = small_research_config(privileged_goal=True, privileged_goal_point="stated")
    out = tmp_path / "stated.pt"
    train(config, [bags], out, steps=2, batch_size=4, cache_dir=tmp_path / "cache", progress=False,
          scene_dirs=(str(dataset),))
    from difnav_policy.checkpoint import CheckpointError, load_checkpoint
    from research.extension import load_research_checkpoint

    with pytest.raises(CheckpointError, match="research"):  # the product does not load a diagnosis control
        load_checkpoint(out)
    policy, _ = load_research_checkpoint(out)
    data = load_research_training_data(policy, [bags], tmp_path / "cache", scene_dirs=(str(dataset),))
    sample = data.dataset[0]
    # the fridge is 6 m ahead of the first pose (the goal itself is 5 m ahead)
    assert sample["stated_goal"][0].tolist() == pytest.approx([0.6, 0.0, 0.6]) and "goal" in sample
    from research.extension import validation

    assert validation.main(["--checkpoint", str(out), "--bags", str(bags), "--scene-dirs", str(dataset)]) == 0
    with pytest.raises(SystemExit):  # without the scenes: a clear error
        validation.main(["--checkpoint", str(out), "--bags", str(bags)])
    with pytest.raises(ValueError, match="dataset folders"):
        train(config, [bags], tmp_path / "no_scenes.pt", steps=1, batch_size=4, cache_dir=tmp_path / "cache",
              progress=False)
    with pytest.raises(ValueError, match="set privileged_goal too"):
        ResearchConfig(privileged_goal_point="stated")
    with pytest.raises(ValueError, match="privileged_goal_point must be one of"):
        ResearchConfig(privileged_goal=True, privileged_goal_point="room")


def test_the_perfect_detector_control_sees_the_landmark_only_in_sight(dataset, tmp_path):
    """privileged_goal_point "landmark_in_sight": the fridge's row, zeroed behind the wall."""
    from difnav_sim.scenes.scene import load_scene
    from research.landmarks.scenes import LandmarkVisibility
    from research.landmarks.targets import LandmarkSight

    poses = [(2.0, 5.0, 0.0, 0.0), (3.0, 5.0, 0.0, 0.0), (4.0, 5.0, 0.0, 0.0), (3.0, 1.0, 0.0, 0.0)]
    bags = tmp_path / "bags"
    write_episode_record(bags / "ep0", record_at(poses, [7.0, 5.0, 0.0]))
    config = small_research_config(privileged_goal=True, privileged_goal_point="landmark_in_sight")
    out = tmp_path / "sight.pt"
    train(config, [bags], out, steps=2, batch_size=2, cache_dir=tmp_path / "cache", progress=False,
          scene_dirs=(str(dataset),))
    with pytest.raises(ValueError, match="dataset folders"):
        train(config, [bags], tmp_path / "no_scenes.pt", steps=1, batch_size=2, cache_dir=tmp_path / "cache",
              progress=False)
    scene = load_scene(dataset / "scenes" / "room" / "room.glb")
    sight = LandmarkSight(scene, [7.0, 5.0, 0.0], LandmarkVisibility(scene.mesh))
    assert sight.row((2.0, 5.0, 0.0, 0.0)).tolist() == pytest.approx([0.6, 0.0, 0.565, 1.0], abs=1e-6)
    assert sight.row((3.0, 1.0, 0.0, 0.0))[3] == 0.0  # behind the wall
    assert not LandmarkSight(scene, [2.0, 2.0, 0.0], sight.visibility).row((2.0, 5.0, 0.0, 0.0)).any()
    policy = tiny_research_policy(privileged_goal=True, privileged_goal_point="landmark_in_sight").eval()
    batch = landmark_batch()  # row 0 in sight, row 1 not
    with torch.no_grad():
        before = policy.state_encoder.encode(batch).state
        batch["landmark"][:, :3] += 0.3
        after = policy.state_encoder.encode(batch).state
    assert not torch.allclose(before[0], after[0])
    assert torch.allclose(before[1], after[1])  # the place of a landmark out of sight is not read


def test_the_landmark_control_gives_stop_signals_the_true_landmark(dataset, tmp_path):
    from difnav_policy.checkpoint import save_checkpoint
    from difnav_policy.model import DifNavPolicy
    from research.stops.stop_signals import main

    from test_train import small_config

    poses = [(2.0, 5.0, 0.0, 0.0), (3.0, 5.0, 0.0, 0.0), (4.0, 5.0, 0.0, 0.0), (3.0, 1.0, 0.0, 0.0)]
    write_episode_record(tmp_path / "bags" / "ep0", record_at(poses, [7.0, 5.0, 0.0]))
    policy = DifNavPolicy(small_config())
    policy.fit_action_stats(torch.randn(16, 1, 2))
    save_checkpoint(tmp_path / "a.pt", policy)
    args = ["--bags", str(tmp_path / "bags"), "--checkpoints", str(tmp_path / "a.pt"), "--out", str(tmp_path / "out"),
            "--cache-dir", str(tmp_path / "cache"), "--no-progress"]
    assert main(args + ["--landmark-control", str(dataset)]) == 0
    traces = json.loads((tmp_path / "out" / "a.json").read_text())
    # decision 1 has no valid label (the test episode's), so steps 0, 2, 3 remain
    assert [d["goal_distance_m"] for d in traces["episodes"][0]["decisions"]] == pytest.approx([5.65, 3.65, 10.0])
    assert traces["options"]["landmark_control"] == [str(dataset)]
    with pytest.raises(SystemExit):
        main(args + ["--landmark-control", str(tmp_path / "nowhere")])
