"""Teacher-forced stop signals on bags: every labelled decision in order, the heads' outputs as
one forward pass gives them, instructions swapped between episodes, and the command's checks."""

import json

import numpy as np
import pytest
import torch

from difnav_policy.checkpoint import save_checkpoint
from difnav_policy.data.bags import write_episode_record
from difnav_policy.data.training_data import load_training_data
from difnav_policy.history import collate_policy_batches
from difnav_policy.model import DifNavPolicy
from research.stops.stop_rules import load_traces
from research.stops.stop_signals import main, recorded_agreement

from test_train import episode, small_config


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("signals")
    rng = np.random.default_rng(0)
    for i in range(3):
        write_episode_record(root / "bags" / f"ep{i}", episode(i, rng))
    torch.manual_seed(0)
    policy = DifNavPolicy(small_config())
    policy.fit_action_stats(torch.randn(16, 1, 2))
    save_checkpoint(root / "a.pt", policy)
    return root, policy


def test_signals_are_the_heads_on_every_labelled_decision(setup):
    root, policy = setup
    cache = root / "cache"
    assert main(["--bags", str(root / "bags"), "--checkpoints", str(root / "a.pt"), "--out", str(root / "out"),
                 "--cache-dir", str(cache), "--batch-size", "3", "--no-progress"]) == 0
    episodes = load_traces(root / "out" / "a.json")
    data = load_training_data(policy, [root / "bags"], cache_dir=cache)
    assert [len(e["decisions"]) for e in episodes] == [3, 4, 4]  # episode 0's decision 1 has no label
    assert [d["step"] for d in episodes[0]["decisions"]] == [0, 2, 3]
    policy.eval()
    for i, sample in enumerate(data.samples):
        d = episodes[sample.episode]["decisions"][[s.decision for s in data.samples
                                                   if s.episode == sample.episode].index(sample.decision)]
        batch = collate_policy_batches([data.dataset[i]])
        with torch.no_grad():
            s = policy.state(batch)
            _, score, stop = policy.distance_head.decide(policy.stop_logit(batch, s))
        assert d["stop_score"] == pytest.approx(float(score[0]), abs=1e-5)
        assert d["policy_stop"] == bool(stop[0])
        assert d["distance_to_goal_m"] == pytest.approx(sample.distance)
    # the bags recorded 0.0 as the policy's stop score, which this untrained head does not say
    assert recorded_agreement(episodes) > 0.01


def test_swapped_instructions_change_the_signals(setup):
    root, _ = setup
    assert main(["--bags", str(root / "bags"), "--checkpoints", str(root / "a.pt"), "--out", str(root / "swap"),
                 "--cache-dir", str(root / "cache"), "--swap-instructions", "--no-progress"]) == 0
    same = json.loads((root / "out" / "a.json").read_text())["episodes"]
    swapped = json.loads((root / "swap" / "a.json").read_text())
    assert swapped["options"]["swapped_instructions"] is True
    a = [d["stop_score"] for e in same for d in e["decisions"]]
    b = [d["stop_score"] for e in swapped["episodes"] for d in e["decisions"]]
    assert len(a) == len(b) and not np.allclose(a, b)


def test_wrong_arguments(setup, tmp_path):
    root, _ = setup
    with pytest.raises(SystemExit):  # two checkpoints would write the same file
        main(["--bags", str(root / "bags"), "--checkpoints", str(root / "a.pt"), str(root / "a.pt"),
              "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["--bags", str(root / "bags"), "--checkpoints", str(tmp_path / "missing.pt"), "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["--bags", str(tmp_path), "--checkpoints", str(root / "a.pt"), "--out", str(tmp_path / "o")])
