"""Training from episode bags: overfitting a tiny set, checkpoint that acts, resume, init, cache."""

import json
import math
import os

import numpy as np
import pytest
import torch

from difnav_policy.checkpoint import load_checkpoint
from difnav_policy.data.bags import write_episode_record
from difnav_policy.data.features import FeatureCache
from difnav_policy.data.records import DecisionRecord, EpisodeRecord
from difnav_policy.model import DifNavConfig, DifNavPolicy
from difnav_policy.cli.train import main
from difnav_policy.data.training_data import load_training_data
from difnav_policy.training.train import train

# A small policy so that a few dozen CPU steps overfit a dozen samples.
CONFIG = dict(rgb_input_size=32, depth_input_size=32, hidden_size=64, num_heads=4,
              down_dims=(32, 64, 128), diffusion_step_embed_dim=32, depth_cnn_channels=(8, 16, 32, 32),
              distance_mlp=(32, 16), instruction_layers=1, cross_modal_layers=1, panorama_layers=1)
TURNS = (-0.6, 0.0, 0.6)


def small_config():
    return DifNavConfig.preset("cpu", **CONFIG)


def episode(index, rng, decisions=4):
    """A walk whose every turn is written into the panorama's red channel (learnable)."""
    out, (x, y, yaw) = [], (0.0, 0.0, 0.0)
    for step in range(decisions):
        turn = TURNS[int(rng.integers(3))]
        rgb = np.zeros((12, 16, 16, 3), np.uint8)
        rgb[..., 0] = int(127 + 180 * turn)
        rgb[..., 1] = rng.integers(0, 256)
        waypoint = np.array([x + 0.5 * math.cos(yaw + turn), y + 0.5 * math.sin(yaw + turn), 0.0])
        out.append(DecisionRecord(
            step=step, rgb=rgb, depth=np.full((12, 16, 16), 2.0 + step, np.float32),
            headings=(np.arange(12) * np.pi / 6).astype(np.float32), pose=(x, y, 0.0, yaw),
            label_valid=step != 1 or index != 0, expert_waypoint=waypoint,
            expert_stop=step == decisions - 1, expert_geodesic_distance=3.0 - 0.5 * step,
            expert_executed=True, executed_waypoint=waypoint, executed_stop=False,
            policy_waypoint=waypoint, policy_stop=False, policy_predicted_distance=0.0))
        x, y, yaw = waypoint[0], waypoint[1], yaw + turn
    return EpisodeRecord(episode_id=str(index), instruction=("turn left", "turn right", "go on")[index],
                         decisions=out)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    # One thread: the test machine's two cores are shared; several threads then spin and crawl.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def bag_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    rng = np.random.default_rng(0)
    for i in range(3):
        write_episode_record(root / f"ep{i}", episode(i, rng), storage="sqlite3" if i == 2 else "mcap")
    return root


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("features")


def fixed_noise_loss(policy, batch, draws=6):
    """Diffusion+distance loss with fixed noise and timesteps, dropout off: comparable across weights."""
    policy.eval()
    with torch.no_grad():
        return float(np.mean([policy.compute_loss(batch, generator=torch.Generator().manual_seed(k))["loss"]
                              for k in range(draws)]))


def test_overfitting_lowers_loss_and_checkpoint_acts(bag_dir, cache_dir, tmp_path):
    out = train(small_config(), [bag_dir], tmp_path / "ck.pt", steps=60, batch_size=16, lr=1e-3,
                warmup_steps=5, log_every=1, cache_dir=cache_dir, progress=False, seed=0)
    assert out == tmp_path / "ck.pt"

    torch.manual_seed(0)  # train() seeds the same way before building the policy
    initial = DifNavPolicy(small_config())
    data = load_training_data(initial, [bag_dir], cache_dir)
    assert len(data.samples) == 11  # 12 decisions, one without a valid label
    initial.fit_action_stats(torch.from_numpy(np.stack([s.action for s in data.samples])))
    batch = data.dataset.collate([data.dataset[i] for i in range(len(data.dataset))])

    policy, extra = load_checkpoint(out)
    torch.testing.assert_close(policy.action_min, initial.action_min)
    torch.testing.assert_close(policy.action_max, initial.action_max)
    before, after = fixed_noise_loss(initial, batch), fixed_noise_loss(policy, batch)
    assert after < 0.7 * before, (before, after)  # measured here: 1.05 -> 0.52
    assert extra["train_state"]["step"] == 60 and extra["num_samples"] == 11

    acted = policy.act(batch, num_samples=4, generator=torch.Generator().manual_seed(0))
    assert acted.samples.shape == (11, 4, 1, 2) and acted.chosen.shape == (11, 1, 2)
    assert torch.isfinite(acted.samples).all() and acted.stop.shape == (11,)

    log = json.loads((tmp_path / "ck.log.json").read_text())
    assert log["steps"] == 60 and log["samples_per_s"] > 0 and len(log["losses"]) == 60
    assert {"loss", "diffusion", "distance", "lr"} <= set(log["losses"][0])


def test_resume_continues_step_count(bag_dir, cache_dir, tmp_path):
    out = tmp_path / "ck.pt"
    train(small_config(), [bag_dir], out, steps=4, batch_size=4, cache_dir=cache_dir,
          progress=False, log_every=1)
    first = load_checkpoint(out)[1]["train_state"]
    train(None, [bag_dir], out, resume=True, steps=7, batch_size=4, cache_dir=cache_dir,
          progress=False, log_every=1)
    state = load_checkpoint(out)[1]["train_state"]
    assert state["step"] == 7 and state["scheduler"]["last_epoch"] == 7
    assert state["ema"]["optimization_step"] == 7
    assert [e["step"] for e in state["history"]] == list(range(1, 8))
    assert state["history"][:4] == first["history"]
    log = json.loads((tmp_path / "ck.log.json").read_text())
    assert log["steps_this_run"] == 3 and log["steps"] == 7


def test_init_keeps_its_action_stats_and_cli(bag_dir, cache_dir, tmp_path):
    base = tmp_path / "base.pt"
    config_file = tmp_path / "config.json"
    config_file.write_text(json.dumps(small_config().to_dict()))
    assert main(["--bags", str(bag_dir), "--out", str(base), "--config", str(config_file),
                 "--steps", "2", "--batch-size", "4", "--cache-dir", str(cache_dir),
                 "--no-progress"]) == 0
    stats = load_checkpoint(base)[0].action_max.clone()
    tuned = train(None, [bag_dir], tmp_path / "tuned.pt", init=base, steps=2, batch_size=4,
                  cache_dir=cache_dir, spacing=0.25, progress=False)
    torch.testing.assert_close(load_checkpoint(tuned)[0].action_max, stats)


def test_a_warm_start_changes_the_config_and_keeps_every_weight_that_fits(bag_dir, cache_dir, tmp_path):
    from difnav_policy.training.train import warm_start

    torch.manual_seed(0)
    base = DifNavPolicy(DifNavConfig.preset("cpu", **{**CONFIG, "episode_progress": True}))
    changed = warm_start(base, {"episode_progress": False})
    assert not changed.config.episode_progress and changed.state_encoder.progress_proj is None
    kept = changed.state_dict()
    assert all(torch.equal(v, base.state_dict()[k]) for k, v in kept.items())
    assert not any(k.startswith("state_encoder.progress_proj") for k in kept)
    with pytest.raises(ValueError, match="no DifNavConfig fields"):
        warm_start(base, {"no_such_field": 1})
    with pytest.raises(ValueError, match="shape"):
        warm_start(base, {"hidden_size": base.config.hidden_size * 2})
    # the command line: --set needs --init and FIELD=VALUE; the tuned checkpoint has the change
    first = tmp_path / "first.pt"
    train(small_config(), [bag_dir], first, steps=1, batch_size=4, cache_dir=cache_dir, spacing=0.25,
          progress=False)
    out = tmp_path / "warm.pt"
    assert main(["--bags", str(bag_dir), "--out", str(out), "--init", str(first), "--set",
                 "episode_progress=true", "--steps", "1", "--batch-size", "4", "--cache-dir",
                 str(cache_dir), "--spacing", "0.25", "--no-progress"]) == 0
    assert load_checkpoint(out)[0].config.episode_progress is True
    for argv in (["--set", "episode_progress=true"], ["--init", str(first), "--set", "episode_progress"]):
        with pytest.raises(SystemExit):
            main(["--bags", str(bag_dir), "--out", str(tmp_path / "bad.pt"), "--steps", "1", *argv])


def test_feature_cache_is_reused_and_invalidated(bag_dir, tmp_path):
    policy = DifNavPolicy(small_config())
    data = load_training_data(policy, [bag_dir], tmp_path / "cache")
    cache = FeatureCache(policy, tmp_path / "cache")
    assert all(cache.has(b) for b in data.bags)
    again = cache.load(data.bags[0])
    torch.testing.assert_close(again.panorama["rgb"], data.features[0].panorama["rgb"])
    (mcap,) = data.bags[0].glob("*.mcap")
    stat = mcap.stat()
    os.utime(mcap, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    try:
        assert not cache.has(data.bags[0])
    finally:
        os.utime(mcap, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    other = FeatureCache(DifNavPolicy(DifNavConfig.preset("cpu", **{**CONFIG, "depth_input_size": 16})),
                         tmp_path / "cache")
    assert not other.has(data.bags[0])


def test_wrong_arguments(tmp_path):
    with pytest.raises(ValueError, match="exactly one of epochs or steps"):
        train(small_config(), [tmp_path], tmp_path / "x.pt", epochs=1, steps=1)
    with pytest.raises(ValueError, match="no training samples"):
        train(small_config(), [tmp_path], tmp_path / "x.pt", steps=1, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="neither a preset"):
        train("tiny", [tmp_path], tmp_path / "x.pt", steps=1)


def test_packed_samples_give_the_collated_batches(bag_dir, cache_dir):
    """The packed fast path and the per-sample reference path build the same batch."""
    from difnav_policy.data.features import PackedSamples
    from difnav_policy.data.training_data import load_training_data

    data = load_training_data(DifNavPolicy(small_config()), [bag_dir], cache_dir)
    packed = PackedSamples(data.dataset)
    assert len(packed) == len(data.dataset)
    picks = [len(data.dataset) - 1, 0, 2, 5]
    reference = data.dataset.collate([data.dataset[i] for i in picks])
    fast = packed.batch(picks)
    assert set(fast) == set(reference)
    for key in reference:
        assert torch.equal(fast[key], reference[key]), key
    # the episodes' features now share the packed tables' memory (no second copy)
    for key, table in packed.tables.items():
        assert all(f.panorama[key].untyped_storage().data_ptr() == table.untyped_storage().data_ptr()
                   for f in data.features)


def test_held_out_validation_is_logged_and_plotted(bag_dir, cache_dir, tmp_path):
    from difnav_policy.training.train import train

    out = tmp_path / "val.pt"
    train(small_config(), [bag_dir], out, steps=6, batch_size=4, cache_dir=cache_dir, progress=False,
          val_bags=[bag_dir], val_every=3)
    log = json.loads(out.with_name("val.log.json").read_text())
    held = [h for h in log["losses"] if "val_loss" in h]
    assert [h["step"] for h in held] == [3, 6]
    for h in held:
        assert math.isfinite(h["val_loss"]) and 0.0 <= h["val_angle_deg"] <= 180.0
        assert 0.0 <= h["val_stop_accuracy"] <= 1.0 and h["val_distance_mae_m"] >= 0.0
    assert out.with_name("val.curves.png").stat().st_size > 1000


def test_decision_kinds_and_shuffled_instructions():
    from difnav_policy.data.samples import decision_kinds
    from difnav_policy.training.validation import shuffled_instructions

    # newest past point straight behind (bearing 180 deg): travel is forward
    behind = [0.05, 0.0, -1.0, 0.05, 0.1]
    batch = {"action": torch.tensor([[[0.5, 0.0]], [[0.5, 0.0]], [[0.0, 0.5]]]),
             "history_mask": torch.tensor([[False], [True], [True]]),
             "history_geometry": torch.tensor([[[0.0] * 5], [behind], [behind]]),
             "instr_tokens": torch.arange(3.0)[:, None, None].expand(3, 2, 4).clone(),
             "instr_mask": torch.ones(3, 2, dtype=torch.bool)}
    assert decision_kinds(batch).tolist() == ["first", "straight", "turn"]
    shuffled = shuffled_instructions(batch, shift=1)
    assert shuffled["instr_tokens"][:, 0, 0].tolist() == [2.0, 0.0, 1.0]
    assert torch.equal(shuffled["action"], batch["action"])


def test_grounding_table_cli(bag_dir, cache_dir, tmp_path, capsys, monkeypatch):
    from difnav_policy.cli import validation
    from difnav_policy.training.train import train

    out = tmp_path / "g.pt"
    train(small_config(), [bag_dir], out, steps=2, batch_size=4, cache_dir=cache_dir, progress=False)
    monkeypatch.setenv("DIFNAV_FEATURE_CACHE", str(cache_dir))
    assert validation.main(["--checkpoint", str(out), "--bags", str(bag_dir)]) == 0
    table = capsys.readouterr().out
    assert "| first |" in table and "| turn |" in table and "shuffled instruction" in table
    with pytest.raises(SystemExit):
        validation.main(["--checkpoint", str(tmp_path / "missing.pt"), "--bags", str(bag_dir)])


def test_hard_decisions_can_be_drawn_more_often(bag_dir, cache_dir, tmp_path, caplog):
    import logging

    from difnav_policy.training.config import TrainConfig, TrainConfigError
    from difnav_policy.training.train import train

    with pytest.raises(TrainConfigError, match="hard_decision_weight"):
        TrainConfig(steps=1, hard_decision_weight=0.0).validate()
    with caplog.at_level(logging.INFO, logger="difnav_policy.training.train"):
        train(small_config(), [bag_dir], tmp_path / "hard.pt", steps=3, batch_size=4, cache_dir=cache_dir,
              progress=False, hard_decision_weight=4.0)
    assert any("hard decisions (first, turns)" in r.getMessage() for r in caplog.records)
    assert (tmp_path / "hard.pt").is_file()


def test_frozen_depth_cnn_keeps_its_weights_and_encodes_the_views_once(bag_dir, cache_dir, tmp_path):
    from difnav_policy.data.features import PackedSamples
    from difnav_policy.data.training_data import load_training_data
    from difnav_policy.training.train import train

    base = train(small_config(), [bag_dir], tmp_path / "base.pt", steps=2, batch_size=4,
                 cache_dir=cache_dir, progress=False)
    with pytest.raises(ValueError, match="needs init or resume"):
        train(small_config(), [bag_dir], tmp_path / "x.pt", steps=1, cache_dir=cache_dir,
              progress=False, freeze_depth_cnn=True)
    frozen = train(None, [bag_dir], tmp_path / "frozen.pt", init=base, steps=4, batch_size=4, lr=1e-2,
                   cache_dir=cache_dir, progress=False, freeze_depth_cnn=True)
    before, after = load_checkpoint(base)[0], load_checkpoint(frozen)[0]
    for (name, old), new in zip(before.state_encoder.depth_cnn.state_dict().items(),
                                after.state_encoder.depth_cnn.state_dict().values()):
        assert torch.equal(old, new), name
    assert not torch.equal(before.state_encoder.rgb_proj.linear.weight,
                           after.state_encoder.rgb_proj.linear.weight)

    # Depth encoded as the episodes are read gives the loss of the images through the CNN.
    cnn = after.state_encoder.depth_cnn
    data = load_training_data(after, [bag_dir], cache_dir)
    encoded = load_training_data(after, [bag_dir], cache_dir, depth_cnn=cnn)
    assert all(f.panorama["depth"].dim() == 5 for f in data.features)
    assert all(f.panorama["depth"].shape == (g.panorama["depth"].shape[0], g.panorama["depth"].shape[1], cnn.out_dim)
               for f, g in zip(encoded.features, data.features))
    with pytest.raises(ValueError, match="not preprocessed depth images"):
        encoded.features[0].encode_depth(cnn)
    images, features = PackedSamples(data.dataset), PackedSamples(encoded.dataset)
    picks = list(range(len(images)))
    a = fixed_noise_loss(after, images.batch(picks))
    b = fixed_noise_loss(after, features.batch(picks))
    assert a == pytest.approx(b, rel=1e-5)
    # the episodes view the packed table: nothing but the encoded features is held
    table = features.tables["depth"]
    assert table.shape[1:] == (encoded.features[0].panorama["depth"].shape[1], cnn.out_dim)
    assert all(f.panorama["depth"].untyped_storage().data_ptr() == table.untyped_storage().data_ptr()
               for f in encoded.features)


def test_float16_feature_tables_halve_the_memory_and_give_float32_batches(bag_dir, cache_dir, tmp_path):
    from difnav_policy.data.features import PackedSamples
    from difnav_policy.training.config import TrainConfig, TrainConfigError
    from difnav_policy.cli.train import parse_args

    policy = DifNavPolicy(small_config())
    full = PackedSamples(load_training_data(policy, [bag_dir], cache_dir).dataset)
    data = load_training_data(policy, [bag_dir], cache_dir, feature_dtype=torch.float16)
    half = PackedSamples(data.dataset)
    for key, table in half.tables.items():
        assert table.dtype == torch.float16 and 2 * table.nbytes == full.tables[key].nbytes, key
    picks = [len(half) - 1, 0, 3]
    a, b = full.batch(picks), half.batch(picks)
    reference = data.dataset.collate([data.dataset[i] for i in picks])
    for key in a:
        assert b[key].dtype == a[key].dtype and reference[key].dtype == a[key].dtype, key
        assert torch.allclose(b[key].float(), a[key].float(), rtol=1e-3, atol=1e-3), key
        assert torch.equal(reference[key], b[key]), key
    out = train(small_config(), [bag_dir], tmp_path / "half.pt", steps=2, batch_size=4,
                cache_dir=cache_dir, progress=False, feature_dtype="float16")
    assert load_checkpoint(out)[0] is not None
    with pytest.raises(TrainConfigError, match="feature_dtype must be one of"):
        TrainConfig(steps=1, feature_dtype="float64").validate()
    args = parse_args(["--bags", "b", "--out", "o.pt", "--steps", "1", "--feature-dtype", "float16"])
    assert args.train_config.feature_dtype == "float16"
    with pytest.raises(SystemExit):
        parse_args(["--bags", "b", "--out", "o.pt", "--steps", "1", "--feature-dtype", "int8"])


def test_train_only_the_distance_head_keeps_every_other_weight(bag_dir, cache_dir, tmp_path, monkeypatch):
    from difnav_policy.training.config import TrainConfig, TrainConfigError
    from difnav_policy.cli.train import parse_args

    base = train(small_config(), [bag_dir], tmp_path / "base.pt", steps=2, batch_size=4,
                 cache_dir=cache_dir, progress=False)
    with pytest.raises(ValueError, match="needs init or resume"):
        train(small_config(), [bag_dir], tmp_path / "x.pt", steps=1, cache_dir=cache_dir,
              progress=False, train_only=("distance_head",))
    with pytest.raises(ValueError, match="no \\['goal_head'\\]"):
        train(None, [bag_dir], tmp_path / "x.pt", init=base, steps=1, cache_dir=cache_dir,
              progress=False, train_only=("goal_head",))
    with pytest.raises(TrainConfigError, match="train_only must name"):
        TrainConfig(steps=1, train_only=("unet",)).validate()
    assert parse_args(["--bags", "b", "--out", "o.pt", "--steps", "1", "--train-only",
                       "distance_head"]).train_config.train_only == ("distance_head",)

    # Held-out measurements in between must not put the fixed modules back in training mode
    # (dropout, batch-norm statistics): every training step sees them in eval mode.
    modes, compute_loss = [], DifNavPolicy.compute_loss

    def recording(policy, batch, generator=None, **kwargs):
        if policy.training:
            modes.append((policy.state_encoder.training, policy.distance_head.training))
        return compute_loss(policy, batch, generator, **kwargs)

    monkeypatch.setattr(DifNavPolicy, "compute_loss", recording)
    head = train(None, [bag_dir], tmp_path / "head.pt", init=base, steps=4, batch_size=4, lr=1e-2,
                 cache_dir=cache_dir, progress=False, train_only=("distance_head",),
                 val_bags=[bag_dir], val_every=1)
    assert modes == [(False, True)] * 4
    before, after = load_checkpoint(base)[0].state_dict(), load_checkpoint(head)[0].state_dict()
    changed = sorted(k for k in before if not torch.equal(before[k], after[k]))
    assert changed and all(k.startswith("distance_head.") for k in changed), changed


def test_a_stop_encoder_starts_as_the_state_encoder_and_trains_alone(bag_dir, cache_dir, tmp_path):
    from difnav_policy.data.features import PackedSamples
    from difnav_policy.training.train import warm_start

    base = train(small_config(), [bag_dir], tmp_path / "base.pt", steps=2, batch_size=4,
                 cache_dir=cache_dir, progress=False)
    source = load_checkpoint(base)[0]
    branched = warm_start(source, {"stop_encoder": True})
    assert source.stop_encoder is None and branched.stop_encoder is not None
    data = load_training_data(source, [bag_dir], cache_dir)
    batch = PackedSamples(data.dataset).batch(list(range(4)))
    # Before any training the branch changes nothing: the same stop, the same motion.
    a = source.act(batch, num_samples=3, generator=torch.Generator().manual_seed(0))
    b = branched.act(batch, num_samples=3, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(a.predicted_distance, b.predicted_distance, atol=1e-6)
    assert torch.allclose(a.samples, b.samples, atol=1e-6)

    stop = train(None, [bag_dir], tmp_path / "stop.pt", init=base, init_changes={"stop_encoder": True},
                 steps=4, batch_size=4, lr=1e-2, cache_dir=cache_dir, progress=False,
                 train_only=("stop_encoder", "distance_head"), freeze_depth_cnn=True)
    trained = load_checkpoint(stop)[0]
    before, after = source.state_dict(), trained.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before if not k.startswith("distance_head."))
    moved = [k for k in after if k.startswith("stop_encoder.")
             and not torch.equal(after[k], before[k.replace("stop_encoder.", "state_encoder.", 1)])]
    assert moved and not any(".depth_cnn." in k for k in moved)
    c = trained.act(batch, num_samples=3, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(a.samples, c.samples, atol=1e-6)  # the motion is untouched
    assert not torch.allclose(a.predicted_distance, c.predicted_distance)


def test_a_fixed_stop_is_left_out_of_the_training_step(bag_dir, cache_dir, tmp_path, monkeypatch):
    """R1's recipe (the motion trains, the stop encoder and distance head stay fixed) skips the
    distance loss, whose forward pass would train nothing; where L_dist reaches a trained
    encoder it stays in."""
    base = train(small_config(), [bag_dir], tmp_path / "base.pt", steps=2, batch_size=4,
                 cache_dir=cache_dir, progress=False)
    branched = train(None, [bag_dir], tmp_path / "branched.pt", init=base, init_changes={"stop_encoder": True},
                     steps=1, batch_size=4, cache_dir=cache_dir, progress=False,
                     train_only=("stop_encoder", "distance_head"), freeze_depth_cnn=True)
    calls, compute_loss = [], DifNavPolicy.compute_loss

    def recording(policy, batch, generator=None, distance=True):
        if policy.training:
            calls.append(distance)
        return compute_loss(policy, batch, generator, distance=distance)

    monkeypatch.setattr(DifNavPolicy, "compute_loss", recording)
    motion = train(None, [bag_dir], tmp_path / "motion.pt", init=branched, steps=3, batch_size=4, lr=1e-2,
                   cache_dir=cache_dir, progress=False, train_only=("state_encoder", "action_head"),
                   freeze_depth_cnn=True, val_bags=[bag_dir], val_every=2)
    assert calls == [False] * 3
    log = json.loads(motion.with_suffix(".log.json").read_text())
    steps = [h for h in log["losses"] if "loss" in h and "val_loss" not in h]
    assert steps and all("distance" not in h and h["loss"] == h["diffusion"] for h in steps)
    assert any("val_distance_mae_m" in h for h in log["losses"])  # the stop is still measured
    before, after = load_checkpoint(branched)[0].state_dict(), load_checkpoint(motion)[0].state_dict()
    changed = {k.split(".")[0] for k in before if not torch.equal(before[k], after[k])}
    assert changed == {"state_encoder", "action_head"}

    calls.clear()
    train(None, [bag_dir], tmp_path / "shared.pt", init=base, steps=2, batch_size=4, cache_dir=cache_dir,
          progress=False, train_only=("state_encoder", "action_head"), freeze_depth_cnn=True)
    assert calls == [True] * 2  # no stop encoder: L_dist trains the shared state encoder


def test_fresh_modules_start_from_new_weights(bag_dir, cache_dir, tmp_path):
    from difnav_policy.cli.train import parse_args
    from difnav_policy.training.train import warm_start

    base = train(small_config(), [bag_dir], tmp_path / "base.pt", steps=2, batch_size=4,
                 cache_dir=cache_dir, progress=False)
    source = load_checkpoint(base)[0]
    torch.manual_seed(1)
    fresh = warm_start(source, {}, fresh=("action_head",))
    before, after = source.state_dict(), fresh.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before if not k.startswith("action_head."))
    assert not all(torch.equal(before[k], after[k]) for k in before if k.startswith("action_head."))
    with pytest.raises(ValueError, match="no module"):
        warm_start(source, {}, fresh=("goal_head",))
    with pytest.raises(SystemExit):
        parse_args(["--bags", "b", "--out", "o.pt", "--steps", "1", "--fresh", "action_head"])
    assert parse_args(["--bags", "b", "--out", "o.pt", "--steps", "1", "--init", "i.pt", "--fresh",
                       "action_head"]).fresh == ["action_head"]
