import gzip
import json
import math

import numpy as np
import pytest

from difnav_sim.tasks.episode import (Episode, GroundTruth, R2RDataset, R2RFormatError, Vocabulary,
                                      discrete_actions, habitat_rotation_to_yaw, habitat_to_position,
                                      load_r2r, position_to_habitat, save_r2r, tokenize,
                                      yaw_to_habitat_rotation)

# A minimal episode written by hand in the real R2R-CE (Habitat, y-up) format.
REAL_EPISODE = {
    "episode_id": 12,
    "trajectory_id": 4,
    "scene_id": "mp3d/17DRP5sb8fy/17DRP5sb8fy.glb",
    "start_position": [1.0, 0.5, -2.0],
    # 90 degrees about +y: sin(45 deg) = cos(45 deg) = 0.70710678
    "start_rotation": [0.0, 0.7071067811865476, 0.0, 0.7071067811865476],
    "info": {"geodesic_distance": 4.5},
    "goals": [{"position": [4.0, 0.5, -6.0], "radius": 3.0}],
    "instruction": {"instruction_text": "Walk past the sofa and stop at the door.",
                    "instruction_tokens": [5, 2, 3, 4]},
    "reference_path": [[1.0, 0.5, -2.0], [2.0, 0.5, -4.0], [4.0, 0.5, -6.0]],
}


def _write_gz(path, data):
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump(data, f)


def test_habitat_position_conversion():
    # habitat (x, y_up, z) = (1, 0.5, -2) -> ours (x, -z, y) = (1, 2, 0.5)
    assert habitat_to_position([1.0, 0.5, -2.0]).tolist() == [1.0, 2.0, 0.5]
    assert position_to_habitat([1.0, 2.0, 0.5]).tolist() == [1.0, 0.5, -2.0]
    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3)) * 10
    assert np.array_equal(position_to_habitat(habitat_to_position(points)), points)
    assert np.array_equal(habitat_to_position(position_to_habitat(points)), points)


def test_habitat_rotation_conversion():
    # identity: Habitat looks along -z, which is our +y: yaw pi/2
    assert habitat_rotation_to_yaw([0, 0, 0, 1]) == pytest.approx(math.pi / 2)
    # 90 deg about +y turns -z into -x: our yaw pi
    assert abs(habitat_rotation_to_yaw(REAL_EPISODE["start_rotation"])) == pytest.approx(math.pi)
    # -90 deg about +y turns -z into +x: yaw 0
    s = math.sin(-math.pi / 4)
    assert habitat_rotation_to_yaw([0, s, 0, math.cos(-math.pi / 4)]) == pytest.approx(0.0, abs=1e-12)
    for yaw in np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 37):
        back = habitat_rotation_to_yaw(yaw_to_habitat_rotation(yaw))
        assert math.remainder(back - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="quaternion"):
        habitat_rotation_to_yaw([0, 0, 0])
    # 90 deg about x: the agent looks straight up
    with pytest.raises(ValueError, match="up or down"):
        habitat_rotation_to_yaw([math.sin(math.pi / 4), 0, 0, math.cos(math.pi / 4)])


def test_real_format_episode_parses(tmp_path):
    path = tmp_path / "val_unseen.json.gz"
    words = ["<PAD>", "<UNK>", "past", "the", "sofa", "walk"]
    _write_gz(path, {"episodes": [REAL_EPISODE], "instruction_vocab": {"word_list": words}})
    _write_gz(tmp_path / "val_unseen_gt.json.gz",
              {"12": {"locations": [[1.0, 0.5, -2.0], [4.0, 0.5, -6.0]], "actions": [1, 1, 0]}})
    dataset = load_r2r(path, scenes_dir=tmp_path / "scene_datasets")
    (episode,) = dataset.episodes
    assert episode.episode_id == "12" and episode.trajectory_id == "4"
    assert episode.scene_id == "17DRP5sb8fy"
    assert episode.start_position.tolist() == [1.0, 2.0, 0.5]
    assert abs(episode.start_yaw) == pytest.approx(math.pi)
    assert episode.goal_position.tolist() == [4.0, 6.0, 0.5]
    assert episode.reference_path[1].tolist() == [2.0, 4.0, 0.5]
    assert episode.success_radius == 3.0 and episode.geodesic_distance == 4.5
    assert dataset.vocab.decode(episode.instruction_tokens) == ["walk", "past", "the", "sofa"]
    assert episode.gt_locations.tolist() == [[1.0, 2.0, 0.5], [4.0, 6.0, 0.5]]
    assert dataset.gt["12"].actions == [1, 1, 0]
    assert dataset.scene_path(episode) == tmp_path / "scene_datasets/mp3d/17DRP5sb8fy/17DRP5sb8fy.glb"
    assert dataset.get(12) is episode
    with pytest.raises(KeyError, match="nope"):
        dataset.get("nope")


def _episode(i, **kw):
    rng = np.random.default_rng(i)
    path = np.cumsum(rng.normal(size=(6, 3)), axis=0)
    fields = dict(episode_id=str(i), trajectory_id=str(i // 3), scene_id="open_area_0001",
                  start_position=path[0], start_yaw=float(rng.uniform(-3, 3)), goal_position=path[-1],
                  success_radius=3.0, geodesic_distance=7.25, instruction=f"Walk to the red sofa {i}.",
                  instruction_tokens=[], reference_path=path, scene_category="open_area",
                  gt_locations=path, gt_actions=[1, 2, 0], max_steps=300)
    fields.update(kw)
    return Episode(**fields)


def test_round_trip_write_then_read_equals(tmp_path):
    episodes = [_episode(i) for i in range(5)] + [_episode(9, episode_id="ep-x", extra={"note": "kept"})]
    vocab = Vocabulary.from_texts(e.instruction for e in episodes)
    for e in episodes:
        e.instruction_tokens = vocab.encode(e.instruction)
    path = save_r2r(R2RDataset(episodes, vocab), tmp_path / "train" / "train.json.gz")
    assert (tmp_path / "train" / "train_gt.json.gz").exists()
    loaded = load_r2r(path)
    assert loaded.vocab == vocab
    assert [e.episode_id for e in loaded] == [e.episode_id for e in episodes]
    for original, back in zip(episodes, loaded):
        # yaw goes through a quaternion: equal to float precision, everything else bit for bit
        assert back.start_yaw == pytest.approx(original.start_yaw, abs=1e-12)
        back.start_yaw = original.start_yaw
        assert back == original
    assert loaded.gt["ep-x"] == GroundTruth(episodes[-1].gt_locations, [1, 2, 0])
    # the file itself is in the Habitat frame: y is up
    with gzip.open(path, "rt") as f:
        raw = json.load(f)
    assert raw["episodes"][0]["start_position"] == position_to_habitat(episodes[0].start_position).tolist()
    assert raw["episodes"][0]["episode_id"] == 0 and raw["episodes"][-1]["episode_id"] == "ep-x"
    # regenerating gives identical bytes
    again = save_r2r(R2RDataset(episodes, vocab), tmp_path / "again" / "train.json.gz")
    assert again.read_bytes() == path.read_bytes()


def test_vocabulary_builds_from_instructions():
    vocab = Vocabulary.from_texts(["Turn left, then walk past the sofa.", "Stop at the door"])
    assert vocab.word_list[:2] == ["<PAD>", "<UNK>"]
    assert tokenize("Walk past the sofa's arm!") == ["walk", "past", "the", "sofa's", "arm"]
    tokens = vocab.encode("turn left at the piano")
    assert vocab.decode(tokens) == ["turn", "left", "at", "the", "<UNK>"]


@pytest.mark.parametrize("key,message", [("start_position", "missing key 'start_position'"),
                                         ("goals", "missing key 'goals'"),
                                         ("info", "missing key 'info'")])
def test_malformed_file_names_file_and_key(tmp_path, key, message):
    broken = {k: v for k, v in REAL_EPISODE.items() if k != key}
    path = tmp_path / "bad.json.gz"
    _write_gz(path, {"episodes": [broken]})
    with pytest.raises(R2RFormatError) as info:
        load_r2r(path)
    assert message in str(info.value) and str(path) in str(info.value) and "episode_id 12" in str(info.value)


def test_malformed_values_and_files(tmp_path):
    path = tmp_path / "bad.json.gz"
    _write_gz(path, {"episodes": [dict(REAL_EPISODE, start_position=[1.0, 2.0])]})
    with pytest.raises(R2RFormatError, match="start_position.*shape"):
        load_r2r(path)
    _write_gz(path, {"no_episodes": []})
    with pytest.raises(R2RFormatError, match="missing key 'episodes'"):
        load_r2r(path)
    (tmp_path / "text.json.gz").write_text("not gzip")
    with pytest.raises(R2RFormatError, match="not a readable"):
        load_r2r(tmp_path / "text.json.gz")
    with pytest.raises(R2RFormatError, match="no such file"):
        load_r2r(tmp_path / "missing.json.gz")


def test_discrete_actions_follow_the_path():
    # facing +x, go 0.5 m along +x (2 forward), then 0.5 m along +y (turn left 90 deg = 6 x 15 deg, 2 forward)
    path = [[0, 0, 0], [0.5, 0, 0], [0.5, 0.5, 0]]
    assert discrete_actions(path, 0.0) == [1, 1] + [2] * 6 + [1, 1, 0]
    # facing +y first: turn right 6 times
    assert discrete_actions(path, math.pi / 2)[:6] == [3] * 6
