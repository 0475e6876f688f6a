"""The first-passage hazard stop on hand-made rollouts: the expected success it maximises, a fit
that learns to stop inside the circle where a per-decision threshold cannot, and its checks."""

import json
import math

import numpy as np
import pytest
import torch

from research.stops.stop_hazard import (HazardConfig, aligned, cross_fitted, episode_features,
                                                  expected_success, fit, hazards, main, own_rule, padded,
                                                  replay)


def rollout(true_m, score, trajectory="r0", final=None, goal_m=None):
    decisions = [{"step": i, "distance_to_goal_m": d, "stop_score": s, "predicted_distance_m": 10 * s,
                  "goal_distance_m": math.nan if goal_m is None else goal_m[i], "path_distance_m": 0.5 * i,
                  "policy_stop": bool(s < 0.15)}
                 for i, (d, s) in enumerate(zip(true_m, score))]
    return {"episode_id": f"{trajectory}-{len(true_m)}", "trajectory_id": trajectory, "scene_category": "open_area",
            "success_radius_m": 3.0, "final_distance_m": true_m[-1] if final is None else final,
            "decisions": decisions}


def test_expected_success_is_the_first_passage_sum():
    e = rollout([5.0, 2.0, 1.0], [0.5, 0.2, 0.1], final=9.0)
    x, mask, inside, ended = padded([[e]])
    h = torch.tensor([[0.5, 0.25, 0.5]])
    got = expected_success(torch.logit(h), mask, inside, ended)
    # stop at 1 (inside): 0.5 * 0.25; at 2 (inside): 0.5 * 0.75 * 0.5; never: ends outside
    assert got.item() == pytest.approx(0.5 * 0.25 + 0.5 * 0.75 * 0.5)
    ended[0] = 1.0
    assert expected_success(torch.logit(h), mask, inside, ended).item() == pytest.approx(
        0.5 * 0.25 + 0.5 * 0.75 * 0.5 + 0.5 * 0.75 * 0.5)


def test_padding_never_stops_and_features_are_causal():
    short, long = rollout([5.0, 2.0], [0.5, 0.1]), rollout([6.0, 5.0, 4.0, 1.0], [0.6, 0.5, 0.4, 0.3])
    x, mask, inside, ended = padded([[short], [long]])
    assert mask.tolist() == [[True, True, False, False], [True] * 4]
    big = torch.full(x.shape[:2], 30.0)  # hazard ~1 everywhere, padding included
    assert expected_success(big, mask, inside, ended)[0].item() == pytest.approx(0.0, abs=1e-6)
    f = episode_features([long])
    changed = rollout([6.0, 5.0, 4.0, 1.0], [0.6, 0.5, 0.4, 0.05])
    assert np.allclose(episode_features([changed])[:3], f[:3])  # the future does not leak back
    assert not np.allclose(episode_features([changed])[3], f[3])


def test_the_fit_learns_a_dip_that_no_threshold_on_the_score_can_use():
    # The score dips by 0.2 on entering the circle, from a level that differs per route: the
    # first passage needs "fell since the last decision", which no fixed threshold sees.
    rng = np.random.default_rng(0)
    episodes = []
    for r in range(40):
        level = rng.uniform(0.2, 0.8)
        enter = int(rng.integers(3, 8))
        true = [8.0 - i for i in range(enter)] + [2.0, 2.5, 5.0, 7.0, 9.0]
        score = [level] * enter + [level - 0.2] * 2 + [level] * 3
        episodes.append([rollout(true, score, trajectory=f"r{r}", final=9.0)])
    model = fit(episodes, HazardConfig(hidden=16, steps=400), progress=False)
    wins = replay(episodes, hazards(model, episodes), 0.5)
    assert np.mean(wins) > 0.9
    assert np.mean(own_rule(episodes, 0)) < 0.5
    # and it holds on routes it was not fitted on
    held_out, own = cross_fitted([episodes], 4, HazardConfig(hidden=16, steps=400), 0.5)
    assert len(held_out) == len(episodes) and np.mean(held_out) > 0.8


def test_sources_must_share_the_motion():
    a = rollout([5.0, 2.0], [0.5, 0.1])
    b = dict(a, decisions=[dict(d, distance_to_goal_m=d["distance_to_goal_m"] + 1) for d in a["decisions"]])
    with pytest.raises(ValueError, match="not the same motion"):
        episode_features([a, b])
    with pytest.raises(ValueError, match="share no episode"):
        aligned([[a], [dict(a, episode_id="other")]])


def test_command_line(tmp_path, capsys):
    rng = np.random.default_rng(1)
    episodes = [rollout([8.0, 6.0, 2.0, 1.0, 4.0], [float(v) for v in rng.uniform(0.1, 0.6, 5)], trajectory=f"r{i}")
                for i in range(6)]
    train = tmp_path / "train.json"
    train.write_text(json.dumps({"options": {"teacher_forced": True}, "episodes": episodes}))
    held = tmp_path / "held.json"
    held.write_text(json.dumps({"options": {"never_stop": True}, "episodes": episodes}))
    assert main(["--train", str(train), "--eval", str(held), str(held), "--steps", "5", "--cross-fit", "3",
                 "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "pooled over the eval runs" in text and "source 0's own rule" in text
    assert "cross-fitted on the eval runs (3 route folds)" in text
    assert (tmp_path / "out" / "hazard.pt").exists()
    stopped = tmp_path / "stopped.json"
    stopped.write_text(json.dumps({"options": {"never_stop": False}, "episodes": episodes}))
    with pytest.raises(SystemExit):
        main(["--train", str(stopped)])
    with pytest.raises(SystemExit):
        main(["--train", str(train), "--hidden", "-1"])
    with pytest.raises(SystemExit):  # more folds than routes
        main(["--train", str(train), "--eval", str(held), "--steps", "2", "--cross-fit", "7"])
