import gzip
import json

import numpy as np
import pytest

from difnav_sim.cli.make_dataset import main as make_dataset_main
from difnav_sim.tasks import dataset as ds
from difnav_sim.tasks.episode import load_r2r, split_path, tokenize


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    manifest = ds.make_dataset(out, scenes_per_category=1, episodes_per_scene=2, seed=5,
                               min_distance=3.0, max_distance=14.0, progress=False)
    return out, manifest


def test_files_and_manifest(tiny):
    out, manifest = tiny
    assert json.loads((out / "dataset.json").read_text()) == manifest
    assert manifest["version"] == ds.GENERATOR_VERSION and manifest["config"]["seed"] == 5
    for split in ds.SPLITS:
        assert (out / "episodes" / split / f"{split}.json.gz").is_file()
        assert (out / "episodes" / split / f"{split}_gt.json.gz").is_file()
    # 3 categories x 1 scene x 2 train routes x 3 instructions = 18; val: 1 route per scene
    assert manifest["splits"]["train"]["episodes"] == 18
    assert manifest["splits"]["train"]["trajectories"] == 6
    assert manifest["splits"]["val_seen"]["episodes"] == 9
    assert manifest["splits"]["val_unseen"]["episodes"] == 9
    for category in ("open_area", "narrow_space", "stairs"):
        scene_id = manifest["splits"]["train"]["per_category"][category]["scenes"][0]
        assert (out / "scenes" / scene_id / f"{scene_id}.glb").is_file()
        assert (out / "scenes" / scene_id / f"{scene_id}.json").is_file()


def test_episodes_load_back_and_are_valid(tiny):
    out, _ = tiny
    from difnav_sim.navigation.navigability import NavigableFloor
    from difnav_sim.scenes.scene import load_scene

    splits = {s: load_r2r(split_path(out, s)) for s in ds.SPLITS}
    seen_train = {e.scene_id for e in splits["train"]}
    assert {e.scene_id for e in splits["val_seen"]} == seen_train
    assert not seen_train & {e.scene_id for e in splits["val_unseen"]}
    # episode ids unique across splits; three instructions share each trajectory
    ids = [e.episode_id for s in splits.values() for e in s]
    assert len(ids) == len(set(ids))
    train = splits["train"]
    by_trajectory = {}
    for e in train:
        by_trajectory.setdefault(e.trajectory_id, []).append(e)
    assert all(len(v) == 3 and len({e.instruction for e in v}) == 3 for v in by_trajectory.values())
    # train and val_seen routes differ even on the same scene
    starts = {tuple(np.round(e.start_position, 3)) for e in train}
    assert not starts & {tuple(np.round(e.start_position, 3)) for e in splits["val_seen"]}
    floors = {}
    for e in train:
        assert 3.0 <= e.geodesic_distance <= 14.0
        path = e.reference_path
        assert np.allclose(path[0], e.start_position) and np.allclose(path[-1], e.goal_position)
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert steps.max() < 0.5
        assert e.geodesic_distance == pytest.approx(steps.sum(), rel=0.15)
        assert e.scene_category in ("open_area", "narrow_space", "stairs")
        assert e.gt_locations is not None and e.gt_actions[-1] == 0
        assert train.vocab.decode(e.instruction_tokens) == tokenize(e.instruction)
        if e.scene_id not in floors:
            floors[e.scene_id] = NavigableFloor.from_mesh(load_scene(train.scene_path(e)).mesh)
        floor = floors[e.scene_id]
        assert floor.component(e.start_position) == floor.component(e.goal_position) >= 0


def test_stairs_scene_has_routes_between_floors(tiny):
    out, _ = tiny
    train = load_r2r(split_path(out, "train"))
    stairs = [e for e in train if e.scene_category == "stairs"]
    assert any(abs(e.goal_position[2] - e.start_position[2]) > 1.0 for e in stairs)
    climbing = [e for e in stairs if abs(e.goal_position[2] - e.start_position[2]) > 1.0]
    assert any(word in e.instruction.lower() for e in climbing for word in ("stairs", "staircase", "upstairs", "downstairs"))


def test_real_r2r_layout_in_file(tiny):
    out, _ = tiny
    with gzip.open(split_path(out, "val_unseen"), "rt") as f:
        raw = json.load(f)
    episode = raw["episodes"][0]
    assert set(episode) >= {"episode_id", "trajectory_id", "scene_id", "start_position", "start_rotation",
                            "info", "goals", "instruction", "reference_path"}
    assert episode["scene_id"].endswith(".glb") and isinstance(episode["episode_id"], int)
    assert raw["instruction_vocab"]["word_list"][:2] == ["<PAD>", "<UNK>"]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="unknown scene categories"):
        ds.make_dataset(tmp_path, categories=["castle"], progress=False)
    with pytest.raises(ValueError, match="min_distance"):
        ds.make_dataset(tmp_path, min_distance=5, max_distance=4, progress=False)
    with pytest.raises(ds.RouteSamplingError, match="no route"):
        ds.make_dataset(tmp_path, categories=["open_area"], scenes_per_category=1, episodes_per_scene=1,
                        min_distance=90.0, max_distance=99.0, progress=False)


def test_cli_is_deterministic_per_seed(tiny, tmp_path, capsys):
    out, _ = tiny
    assert make_dataset_main(["--out", str(tmp_path), "--categories", "open_area", "--scenes-per-category",
                              "1", "--episodes-per-scene", "2", "--seed", "5", "--min-distance", "3",
                              "--max-distance", "14", "--no-progress"]) == 0
    assert "val_unseen" in capsys.readouterr().out
    assert ds.load_manifest(tmp_path)["splits"]["train"]["episodes"] == 6
    # the same seed gives the same scenes, routes and instructions as the open_area part of `tiny`
    a = [e for e in load_r2r(split_path(out, "train")) if e.scene_category == "open_area"]
    b = load_r2r(split_path(tmp_path, "train")).episodes
    assert [e.instruction for e in a] == [e.instruction for e in b]
    assert all(np.array_equal(x.reference_path, y.reference_path) for x, y in zip(a, b))


def test_default_dataset_is_generated_once(tmp_path, monkeypatch):
    monkeypatch.setenv("DIFNAV_DATA_DIR", str(tmp_path / "cache"))
    assert ds.default_dataset_dir() == tmp_path / "cache"
    monkeypatch.setattr(ds, "DEFAULT_CONFIG", dict(ds.DEFAULT_CONFIG, categories=["open_area"],
                                                   scenes_per_category=1, episodes_per_scene=1,
                                                   val_episodes_per_scene=1))
    target = ds.ensure_default_dataset()
    assert target == tmp_path / "cache" / "default"
    assert ds.load_manifest(target)["splits"]["val_unseen"]["episodes"] == 3
    stamp = (target / "dataset.json").stat().st_mtime_ns
    # a second call finds the finished dataset and does nothing
    assert ds.ensure_default_dataset() == target
    assert (target / "dataset.json").stat().st_mtime_ns == stamp
    assert not list((tmp_path / "cache").glob(".default.partial-*"))


def _by_id(dataset_dir, split):
    return {e.episode_id: e for e in load_r2r(split_path(dataset_dir, split))}


def test_extra_training_data_leaves_the_standard_splits_unchanged(tiny, tmp_path):
    out, _ = tiny
    manifest = ds.make_dataset(tmp_path, scenes_per_category=1, episodes_per_scene=2, seed=5,
                               min_distance=3.0, max_distance=14.0, progress=False,
                               extra_train_routes_per_scene=1, extra_train_scenes_per_category=1)
    for split in ("val_seen", "val_unseen", "train"):
        standard, extended = _by_id(out, split), _by_id(tmp_path, split)
        assert set(standard) <= set(extended)
        for episode_id, a in standard.items():
            b = extended[episode_id]
            assert (a.instruction, a.scene_id, a.trajectory_id) == (b.instruction, b.scene_id, b.trajectory_id)
            assert np.array_equal(a.reference_path, b.reference_path) and a.start_yaw == b.start_yaw
    train = manifest["splits"]["train"]
    # per category: 2 + 1 routes in the seen scene, 2 + 1 in the extra train-only scene
    assert all(c["trajectories"] == 6 and len(c["scenes"]) == 2 for c in train["per_category"].values())
    assert manifest["config"]["extra_train_scenes_per_category"] == 1
    # the train-only scenes are new: neither val_seen's nor val_unseen's
    extra_scenes = {s for c in train["per_category"].values() for s in c["scenes"]}
    held_out = {s for split in ("val_seen", "val_unseen")
                for c in manifest["splits"][split]["per_category"].values() for s in c["scenes"]}
    assert len(extra_scenes - held_out) == 3 and not (extra_scenes - held_out) & held_out
    with pytest.raises(ValueError, match="extra_train"):
        ds.make_dataset(tmp_path / "bad", extra_train_routes_per_scene=-1, progress=False)


def test_shared_start_routes_differ_only_by_goal(tmp_path):
    ds.make_dataset(tmp_path, categories=["open_area"], scenes_per_category=1, episodes_per_scene=1,
                    seed=5, min_distance=3.0, max_distance=14.0, progress=False,
                    extra_train_routes_per_scene=6, goals_per_start=3)
    added = [e for e in load_r2r(split_path(tmp_path, "train")) if int(e.trajectory_id) >= 1]
    groups: dict[tuple, set] = {}
    for e in added:
        pose = (tuple(np.round(e.start_position, 6)), round(e.start_yaw, 9))
        groups.setdefault(pose, set()).add(e.trajectory_id)
    assert sorted(len(g) for g in groups.values()) == [3, 3]  # two starts, three routes each
    for members in groups.values():
        goals = [next(e.goal_position for e in added if e.trajectory_id == t) for t in members]
        assert min(np.linalg.norm(a[:2] - b[:2]) for i, a in enumerate(goals) for b in goals[i + 1:]) > 0.5
    with pytest.raises(ValueError, match="goals_per_start"):
        ds.make_dataset(tmp_path / "bad", goals_per_start=0, progress=False)
