"""`dagger collect`'s choice of policy: --checkpoint, none for expert demonstrations (alpha 1),
else the bundled checkpoint, as the navigator node defaults to; no ROS graph is started."""

from pathlib import Path
from types import SimpleNamespace

import pytest

from difnav_policy.dagger import collect
from difnav_policy.experiments import dagger_protocol
from difnav_policy.resources import default_checkpoint_path


@pytest.fixture
def bundled(monkeypatch, tmp_path):
    """A stand-in for the bundled checkpoint, so that the tests do not depend on the checkout."""
    assert collect.default_checkpoint_path is default_checkpoint_path  # the navigator's default
    path = tmp_path / "difnav_default.pt"
    path.write_bytes(b"")
    monkeypatch.setattr(collect, "default_checkpoint_path", lambda: path)
    return path


def test_alpha_below_one_without_a_checkpoint_rolls_out_the_bundled_one(bundled, capsys):
    assert collect.collect_checkpoint(0.1, None) == bundled
    assert f"bundled checkpoint {bundled}" in capsys.readouterr().err


def test_a_given_checkpoint_and_expert_demonstrations_are_left_as_asked(bundled, capsys):
    given = Path("runs/round_3/checkpoint.pt")
    assert collect.collect_checkpoint(0.1, given) == given
    assert collect.collect_checkpoint(1.0, given) == given
    assert collect.collect_checkpoint(1.0, None) is None
    assert capsys.readouterr().err == ""


def test_the_command_line_passes_the_bundled_checkpoint_to_collect(bundled, monkeypatch, tmp_path,
                                                                    capsys):
    calls = []

    def fake_collect(dataset, split, ids, bag_dir, alpha, checkpoint, out_dir, **options):
        calls.append({"ids": ids, "alpha": alpha, "checkpoint": checkpoint, **options})
        return [object()], [], 1.0

    monkeypatch.setattr(dagger_protocol, "collect", fake_collect)
    monkeypatch.setattr(dagger_protocol, "select_episodes",
                        lambda *args: (None, [SimpleNamespace(episode_id="7")]))
    code = dagger_protocol.main(["collect", "--dataset", str(tmp_path), "--out", str(tmp_path / "bags"),
                        "--alpha", "0.1", "--episodes", "1"])
    assert code == 0
    # No observation: collect() takes it from the checkpoint, not from --config.
    assert calls == [{"ids": ["7"], "alpha": 0.1, "checkpoint": bundled, "seed": 0,
                      "observation": None, "storage": "mcap"}]
    assert "bundled checkpoint" in capsys.readouterr().err


def test_without_a_bundled_checkpoint_it_is_a_clear_error(monkeypatch, tmp_path, capsys):
    def must_not_run(*args, **kwargs):
        raise AssertionError("collect must not run without a policy")

    monkeypatch.setattr(collect, "default_checkpoint_path", lambda: tmp_path / "missing.pt")
    monkeypatch.setattr(dagger_protocol, "collect", must_not_run)
    code = dagger_protocol.main(["collect", "--dataset", str(tmp_path), "--out", str(tmp_path / "bags"),
                        "--alpha", "0.5"])
    assert code == 2
    err = capsys.readouterr().err
    assert "--checkpoint" in err and "missing.pt" in err
