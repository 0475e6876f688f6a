"""The training-throughput benchmark runs on the bundled config and prints samples/s."""

from difnav_policy.bench_training import main


def test_bench_training_prints_samples_per_second(capsys):
    assert main(["--batch-size", "2", "--repeats", "1", "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "samples/s" in out and "depth CNN" in out
