"""The training-throughput benchmark runs on the bundled config and prints samples/s, the
ratio to the previous implementation and the per-component breakdown."""

from difnav_policy.bench_training import main


def test_bench_training_prints_samples_per_second(capsys):
    assert main(["--batch-size", "2", "--repeats", "1", "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "samples/s" in out and "depth CNN" in out and "panorama transformer" in out and "AdamW" in out


def test_bench_training_reference_ratio(capsys):
    assert main(["--batch-size", "2", "--repeats", "1", "--threads", "1", "--clock", "cpu",
                 "--reference", "--no-breakdown"]) == 0
    out = capsys.readouterr().out
    assert "reference (previous implementation)" in out and "speed-up x" in out and "depth CNN" not in out


def test_bench_training_times_the_recipes_step(capsys, tmp_path):
    """--freeze-depth-cnn --train-only: the DAgger recipe's step (cached depth features, a fixed
    stop encoder and distance head, so no L_dist), on a checkpoint's config."""
    import json

    import torch

    from difnav_policy.bench_training import Bench
    from difnav_policy.checkpoint import save_checkpoint
    from difnav_policy.model.config import DifNavConfig
    from difnav_policy.model.policy import DifNavPolicy
    from difnav_policy.resources import package_share_file

    config = json.loads(open(package_share_file("config/bundled.json")).read())
    policy = DifNavPolicy(DifNavConfig.from_dict({**config, "stop_encoder": True, "goal_auxiliary_weight": 0.5}))
    policy.fit_action_stats(torch.tensor([[[-0.6, -0.6]], [[0.6, 0.6]]]))
    ckpt = save_checkpoint(tmp_path / "r1_like.pt", policy)
    args = ["--config", str(ckpt), "--batch-size", "2", "--repeats", "1", "--threads", "1", "--freeze-depth-cnn",
            "--train-only", "state_encoder", "action_head", "goal_head"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "cached depth features, training only state_encoder action_head goal_head, no L_dist" in out
    assert "depth CNN " not in out.split("\n", 1)[1]  # the breakdown: the frozen CNN is not in the step

    bench = Bench(str(ckpt), 2, 1, "wall", False, freeze_depth_cnn=True, train_only=["state_encoder"])
    assert bench.policy.stop_encoder is not None and not bench.policy.stop_encoder.training
    assert not any(p.requires_grad for p in bench.policy.state_encoder.depth_cnn.parameters())
    assert all(p.grad is None for p in bench.policy.distance_head.parameters())
    bench.seconds(1)
    assert all(p.grad is None for p in bench.policy.action_head.parameters())
    assert any(p.grad is not None for p in bench.policy.state_encoder.parameters())


def test_bench_training_refuses_a_module_the_policy_lacks(capsys):
    import pytest

    with pytest.raises(SystemExit) as exit_info:
        main(["--batch-size", "2", "--repeats", "1", "--threads", "1", "--train-only", "no_such_head"])
    assert exit_info.value.code == 2
    assert "the policy has no ['no_such_head']" in capsys.readouterr().err
