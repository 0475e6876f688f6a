"""bench_latency's defaults (the bundled checkpoint at its own num_samples), its FLOPs per decision
and --against REV (a checkpoint from git timed in the same run), on tiny checkpoints."""

import shutil
import subprocess

import pytest

from difnav_policy import bench_latency, resources
from difnav_policy.checkpoint import read_checkpoint_config, save_checkpoint
from difnav_policy.model import DifNavConfig, DifNavPolicy

TINY = dict(num_views=2, rgb_hw=(32, 32), depth_hw=(16, 16), rgb_input_size=32, hidden_size=32, num_heads=4,
            panorama_layers=1, cross_modal_layers=1, instruction_layers=0, down_dims=(16, 32),
            diffusion_step_embed_dim=16, depth_input_size=16, depth_cnn_channels=(8, 16),
            num_inference_steps=2)  # FlopCounterMode is slow on the U-Net: 2 steps, not 10


def tiny_checkpoint(path, num_samples=3, **fields):
    return save_checkpoint(path, DifNavPolicy(DifNavConfig(**TINY, num_samples=num_samples, **fields)))


def git(repo, *args):
    subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                   check=True, capture_output=True)


@pytest.fixture(scope="module")
def tiny_repo(tmp_path_factory):
    """A git repository whose first commit has no checkpoint and whose second bundles a tiny one."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    repo = tmp_path_factory.mktemp("repo")
    git(repo, "init", "-q")
    (repo / "README.md").write_text("x\n")
    git(repo, "add", "README.md")
    git(repo, "commit", "-q", "-m", "no checkpoint yet")
    tiny_checkpoint(repo / bench_latency.CHECKPOINT_IN_GIT, num_samples=2)
    git(repo, "add", bench_latency.CHECKPOINT_IN_GIT)
    git(repo, "commit", "-q", "-m", "bundle")
    return repo


def test_the_default_is_the_bundled_checkpoint_at_its_own_num_samples(tmp_path, monkeypatch, capsys):
    assert resources.default_checkpoint_path().name == resources.BUNDLED_CHECKPOINT
    # The bundled checkpoint stands in as a tiny one: the default must be whatever the package bundles.
    bundled = tiny_checkpoint(tmp_path / "difnav_default.pt", num_samples=3)
    monkeypatch.setattr(resources, "default_checkpoint_path", lambda: bundled)
    bench_latency.main(["--repeats", "1", "--clock", "cpu"])
    out = capsys.readouterr().out
    assert "[difnav_default.pt]" in out and "3 samples (its config's num_samples)" in out
    # A checkpoint named by --configs also runs at its own num_samples; --num-samples overrides it.
    other = tiny_checkpoint(tmp_path / "other.pt", num_samples=5)
    bench_latency.main(["--configs", str(other), "--repeats", "1", "--no-jit"])
    assert "5 samples (its config's num_samples)" in capsys.readouterr().out
    bench_latency.main(["--configs", str(other), "--repeats", "1", "--no-jit", "--num-samples", "4"])
    assert "4 samples (--num-samples)" in capsys.readouterr().out


def test_flops_per_decision_count_the_whole_decision_and_scale_with_samples(tmp_path):
    path = tiny_checkpoint(tmp_path / "tiny.pt")
    small = bench_latency.bench_config(str(path), repeats=1, num_samples=2, jit=False, clock="cpu")
    large = bench_latency.bench_config(str(path), repeats=1, num_samples=4, jit=False, clock="cpu")
    for r in (small, large):
        assert r["decision_flops"] == sum(r["flops"].values()) > 0
        assert all(r["flops"][k] > 0 for k in ("frozen_encoders", "state_encoder", "sampling", "stop"))
        assert r["flops"]["goal_head"] == 0  # the config has none
    # Sampling, the rest of the whole decision's count, is all U-Net steps on all samples: twice the
    # samples, twice its FLOPs, the other parts unchanged.
    assert large["flops"]["sampling"] == 2 * small["flops"]["sampling"]
    assert large["decision_flops"] - small["decision_flops"] == small["flops"]["sampling"]
    assert {k: v for k, v in large["flops"].items() if k != "sampling"} == \
        {k: v for k, v in small["flops"].items() if k != "sampling"}
    # A goal head is counted on its own; the sampling stays what it was.
    goal = bench_latency.bench_config(str(tiny_checkpoint(tmp_path / "goal.pt", goal_auxiliary_weight=0.5)),
                                      repeats=1, num_samples=2, jit=False, clock="cpu")
    assert goal["flops"]["goal_head"] > 0 and goal["flops"]["sampling"] == small["flops"]["sampling"]


def test_against_a_revision_without_it_exits_2_naming_unshallow(tiny_repo, tmp_path, capsys):
    path = tiny_checkpoint(tmp_path / "tiny.pt")
    for rev, says in (("no-such-revision", "is not in the git history"), ("HEAD~1", "has no")):
        with pytest.raises(SystemExit) as exc:
            bench_latency.main(["--configs", str(path), "--against", rev, "--repo", str(tiny_repo),
                                "--repeats", "1"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert says in err and "git fetch --unshallow" in err


def test_against_head_times_both_in_one_run_and_prints_the_ratio(tiny_repo, tmp_path, capsys):
    path = tiny_checkpoint(tmp_path / "new.pt", num_samples=4)
    bench_latency.main(["--configs", str(path), "--against", "HEAD", "--repo", str(tiny_repo), "--repeats", "2",
                        "--clock", "cpu"])
    out = capsys.readouterr().out
    assert "[new.pt]" in out and "[difnav_default.pt at HEAD]" in out and "interleaved across 2 configs" in out
    # Each checkpoint at its own num_samples: the one from git has 2.
    assert "against HEAD (2 samples)" in out
    ratio_line = next(line for line in out.splitlines() if "ratio new / HEAD" in line)
    assert "new.pt (4 samples)" in ratio_line and "median of the 2 interleaved pairs" in ratio_line
    flops_ratio = float(ratio_line.split("FLOPs ")[-1].rstrip("x"))
    assert flops_ratio > 1.0  # twice the samples through the same U-Net


def test_this_repository_holds_the_bundled_checkpoint_at_head(tmp_path):
    try:
        repo = bench_latency.source_repository()
    except bench_latency.BenchError:
        pytest.skip("this source is not a git checkout")
    extracted = bench_latency.checkpoint_at_revision("HEAD", tmp_path, repo)
    assert read_checkpoint_config(extracted).num_samples >= 1
