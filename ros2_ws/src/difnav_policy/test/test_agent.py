"""History features and the NavigatorAgent decision loop (real frozen encoders, random policy)."""

import math

import numpy as np
import pytest
import torch

from difnav_policy.agent import InvalidObservationError, NavigatorAgent, agent_to_world
from difnav_policy.history import HistoryBuffer, build_policy_batch, collate_policy_batches, history_geometry
from difnav_policy.model import DifNavConfig, DifNavPolicy

torch.set_num_threads(1)

V, HW = 4, (32, 40)


def test_history_geometry_values():
    geom = history_geometry((0, 0, 0, math.pi / 2), [(0, 3, 0, 0), (3, 0, 0, 0)], 9.0, [3.0, 6.0], 5, [4, 2])
    assert geom.shape == (2, 5)
    # (0, 3) lies straight ahead of an agent facing +y; (3, 0) lies to its right.
    np.testing.assert_allclose(geom[0], [0.1, 0.0, 1.0, 0.2, 0.1], atol=1e-6)
    np.testing.assert_allclose(geom[1], [0.1, -1.0, 0.0, 0.1, 0.3], atol=1e-6)
    assert history_geometry((0, 0, 0, 0), [], 0, [], 0, []).shape == (0, 5)
    with pytest.raises(ValueError, match="same length"):
        history_geometry((0, 0, 0, 0), [(1, 0, 0, 0)], 0, [0, 1], 0, [0])


def test_history_buffer_forms_and_batch():
    feats = lambda i: {"rgb": torch.full((V, 3), float(i))}  # noqa: E731
    latest, sparse, none = HistoryBuffer(3, "latest"), HistoryBuffer(3, "sparse", 4), HistoryBuffer(3, "current_only")
    for i in range(12):
        for buf in (latest, sparse, none):
            buf.push(feats(i), (i, 0, 0, 0), 0.5 * i, i)
    assert [e.step for e in latest.select()] == [11, 10, 9]
    assert [e.step for e in sparse.select()] == [11, 7, 3]
    assert none.select() == []
    with pytest.raises(ValueError, match="history form"):
        HistoryBuffer(3, "all")
    hist = latest.select()[:2]
    instr = {"tokens": torch.zeros(5, 384), "mask": torch.ones(5, dtype=torch.bool)}
    batch = build_policy_batch({"rgb": torch.full((1, V, 3), 12.0)}, hist, np.zeros(V), instr, (12, 0, 0, 0),
                               6.0, 12, 3, action=[[0.5, 0.0]], distance=2.0, stop=False)
    assert batch["pano_rgb"].shape == (1, 4, V, 3)
    assert batch["pano_rgb"][0, :, 0, 0].tolist() == [12.0, 11.0, 10.0, 0.0]
    assert batch["history_mask"].tolist() == [[True, True, False]]
    assert batch["history_geometry"][0, 2].abs().sum() == 0
    short = {"tokens": torch.zeros(1, 2, 384), "mask": torch.ones(1, 2, dtype=torch.bool)}
    other = build_policy_batch({"rgb": torch.zeros(1, V, 3)}, [], np.zeros(V), short, (0, 0, 0, 0), 0, 0, 3,
                               action=[[0.1, 0.1]], distance=1.0, stop=True)
    both = collate_policy_batches([batch, other])
    assert both["instr_tokens"].shape == (2, 5, 384) and both["instr_mask"][1].tolist() == [True, True] + [False] * 3
    assert both["stop"].tolist() == [False, True]


def test_agent_to_world():
    out = agent_to_world(np.array([[1.0, 0.0], [0.0, 1.0]]), (2.0, 3.0, 0.5, math.pi / 2))
    np.testing.assert_allclose(out, [[2.0, 4.0, 0.5], [1.0, 3.0, 0.5]], atol=1e-9)


@pytest.fixture(scope="module")
def agent():
    torch.manual_seed(0)
    config = DifNavConfig(num_views=V, rgb_hw=HW, depth_hw=HW, rgb_input_size=64, hidden_size=64, num_heads=4,
                          panorama_layers=1, cross_modal_layers=1, instruction_layers=1, down_dims=(32, 64),
                          diffusion_step_embed_dim=32, depth_input_size=16, depth_cnn_channels=(8, 16))
    return NavigatorAgent(DifNavPolicy(config), num_samples=5, seed=1, optimize=False)


def observation(seed):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (V, *HW, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 8.0, (V, *HW)).astype(np.float32)
    headings = np.arange(V) * 2 * math.pi / V
    return rgb, depth, headings


def test_agent_decides_and_keeps_history(agent):
    with pytest.raises(ValueError, match="non-empty"):
        agent.reset("   ")
    agent.reset("Go through the doorway and stop next to the plant.")
    pose = (1.0, 2.0, 0.0, 0.3)
    for step in range(4):
        rgb, depth, headings = observation(step)
        d = agent.decide(rgb, depth, headings, pose)
        assert d.waypoint_world.shape == (3,) and np.all(np.isfinite(d.waypoint_world))
        assert d.samples_world.shape == (5, 3) and np.all(np.isfinite(d.samples_world))
        assert d.waypoint_world[2] == pose[2]
        assert np.linalg.norm(d.waypoint_world[:2] - np.array(pose[:2])) < 2.0
        assert isinstance(d.stop, bool) and d.stop == (d.predicted_distance < d.threshold)
        assert d.latency_s > 0
        pose = (d.waypoint_world[0], d.waypoint_world[1], 0.0, pose[3] + 0.2)
    assert len(agent.history) == 3 and agent.step == 4 and agent.path_distance > 0
    agent.reset("Another episode.")
    assert len(agent.history) == 0 and agent.step == 0


def test_agent_rejects_bad_observations_and_repairs_depth(agent):
    agent.reset("Walk forward.")
    rgb, depth, headings = observation(9)
    with pytest.raises(InvalidObservationError, match="views"):
        agent.decide(rgb[:3], depth[:3], headings[:3], (0, 0, 0, 0))
    with pytest.raises(InvalidObservationError, match="empty"):
        agent.decide(rgb[:, :0], depth, headings, (0, 0, 0, 0))
    with pytest.raises(InvalidObservationError, match="uint8"):
        agent.decide(rgb.astype(np.float32), depth, headings, (0, 0, 0, 0))
    with pytest.raises(InvalidObservationError, match="float"):
        agent.decide(rgb, depth.astype(np.uint16), headings, (0, 0, 0, 0))
    with pytest.raises(InvalidObservationError, match="pose"):
        agent.decide(rgb, depth, headings, (0, float("nan"), 0, 0))
    depth[0, :4] = np.nan
    depth[1, 0, 0] = np.inf
    d = agent.decide(rgb, depth, headings, (0, 0, 0, 0))
    assert np.all(np.isfinite(d.waypoint_world)) and agent.invalid_depth_count == 1


def test_agent_is_reproducible_with_a_seed(agent):
    policy = agent.policy
    runs = []
    for _ in range(2):
        a = NavigatorAgent(policy, num_samples=5, seed=42, optimize=False)
        a.reset("Turn right and wait by the stairs.")
        runs.append([a.decide(*observation(s), (0, 0, 0, 0)).samples_world for s in range(2)])
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


class _Logger:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)

    warning = info


def test_agent_resizes_any_resolution_to_the_checkpoint_and_says_so_once(agent):
    logger = _Logger()
    agent.log = logger
    agent.reset("Walk forward.")
    rgb, depth, headings = observation(9)
    hw = tuple(agent.config.rgb_hw)
    big_rgb = np.repeat(np.repeat(rgb, 3, axis=1), 3, axis=2)
    big_depth = np.repeat(np.repeat(depth, 3, axis=1), 3, axis=2)
    for _ in range(2):
        d = agent.decide(big_rgb, big_depth, headings, (0, 0, 0, 0))
        assert np.all(np.isfinite(d.waypoint_world))
    assert len([l for l in logger.lines if "resized" in l]) == 2  # rgb and depth, once each
    assert f"{hw[1]}x{hw[0]}" in logger.lines[0]


def test_resize_views_keeps_values_and_shapes():
    from difnav_policy.agent import resize_views

    rgb = np.zeros((12, 96, 96, 3), dtype=np.uint8)
    rgb[:, :, :48] = 200
    out = resize_views(rgb, (32, 32))
    assert out.shape == (12, 32, 32, 3) and out.dtype == np.uint8
    assert out[:, :, :15].min() == 200 and out[:, :, 17:].max() == 0
    depth = np.full((12, 96, 96), 2.0, dtype=np.float32)
    depth[:, :, 48:] = 6.0
    small = resize_views(depth, (32, 32))
    assert small.shape == (12, 32, 32) and small[0, 0, 0] == 2.0 and small[0, 0, -1] == 6.0
    large = resize_views(depth[:, :16, :16], (64, 64))  # enlarging: nearest, no invented depths
    assert set(np.unique(large)) <= {2.0, 6.0}


def test_an_episode_seed_makes_the_samples_independent_of_earlier_episodes():
    from difnav_policy.agent import episode_seed

    config = DifNavConfig(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16,
                          hidden_size=32, num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                          distance_mlp=(16,))
    torch.manual_seed(0)
    agent = NavigatorAgent(DifNavPolicy(config), num_samples=3, seed=5, optimize=False)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (12, 16, 16, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 4.0, (12, 16, 16)).astype(np.float32)
    headings = np.linspace(0, 2 * np.pi, 12, endpoint=False)

    def first_samples(earlier_decisions: int):
        agent.reset("walk to the sofa")
        for _ in range(earlier_decisions):
            agent.decide(rgb, depth, headings, (0.0, 0.0, 0.0, 0.0))
        agent.reset("go to the kitchen", seed=episode_seed(5, "go to the kitchen"))
        return agent.decide(rgb, depth, headings, (0.0, 0.0, 0.0, 0.0)).samples_world

    np.testing.assert_array_equal(first_samples(0), first_samples(3))
    assert episode_seed(5, "a") != episode_seed(5, "b") and episode_seed(5, "a") != episode_seed(6, "a")
