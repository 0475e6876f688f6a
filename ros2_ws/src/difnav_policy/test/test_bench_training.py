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
