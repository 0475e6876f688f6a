"""TrainConfig: validation, dict round trip, and the one declaration of its flags that `train`,
`dagger run/pipeline` and `ablations` share (same values as the flags each declared before)."""

import argparse
import dataclasses
import json
import math
from pathlib import Path

import pytest

from difnav_policy.dagger import rounds
from difnav_policy.experiments import ablations, dagger_protocol
from difnav_policy.cli import train as train_cli
from difnav_policy.data.robot_bags import RobotBagOptions
from difnav_policy.model.policy import DifNavPolicy
from difnav_policy.training import train as train_module
from difnav_policy.training.config import (TrainConfig, TrainConfigError, add_train_arguments,
                                           flag, train_config_from_args)


# ----------------------------------------------------------------------------------------------
# The dataclass


def field_docs(cls):
    """{name: its paragraph} of the docstring's Args (entries at 8 spaces, text at 12)."""
    entries, name = {}, None
    for line in cls.__doc__.split("Args:")[1].splitlines():
        if line.startswith(" " * 8) and not line.startswith(" " * 9) and ":" in line:
            name, text = line.strip().split(":", 1)
            entries[name] = text
        elif name and line.strip():
            entries[name] += " " + line.strip()
    return entries


def test_every_field_is_documented_with_its_default_and_has_a_flag():
    docs = field_docs(TrainConfig)
    assert list(docs) == list(TrainConfig.field_names())
    for name, text in docs.items():
        assert "default" in text.lower(), f"TrainConfig.{name}: no default documented"
    parser = argparse.ArgumentParser()
    assert add_train_arguments(parser) == TrainConfig.field_names()
    flags = {option for action in parser._actions for option in action.option_strings}
    assert {flag(name) for name in TrainConfig.field_names()} <= flags


def test_defaults_are_those_train_had():
    config = TrainConfig()
    assert (config.epochs, config.steps, config.batch_size, config.lr, config.weight_decay) == \
        (None, None, 32, 1e-4, 1e-6)
    assert (config.warmup_steps, config.device, config.seed, config.cache_dir) == (None, None, 0, None)
    assert (config.checkpoint_every, config.log_every, config.spacing, config.num_workers) == \
        (1000, 10, None, 0)
    assert (config.progress, config.num_threads, config.distance_loss_weight, config.val_every) == \
        (True, None, None, 250)


@pytest.mark.parametrize("changes, message", [
    ({}, "exactly one of epochs or steps"),
    ({"steps": 5, "epochs": 1}, "exactly one of epochs or steps"),
    ({"steps": 0}, "steps must be an integer >= 1, got 0"),
    ({"epochs": -1}, "epochs must be an integer >= 1"),
    ({"steps": 2.5}, "steps must be an integer"),
    ({"steps": True}, "steps must be an integer"),
    ({"steps": 5, "batch_size": 0}, "batch_size must be an integer >= 1"),
    ({"steps": 5, "lr": 0.0}, "lr must be a finite number > 0"),
    ({"steps": 5, "lr": -1e-4}, "lr must be a finite number > 0"),
    ({"steps": 5, "lr": math.nan}, "lr must be a finite number > 0"),
    ({"steps": 5, "weight_decay": -1.0}, "weight_decay must be a finite number >= 0"),
    ({"steps": 5, "warmup_steps": -1}, "warmup_steps must be an integer >= 0"),
    ({"steps": 5, "distance_loss_weight": -1.0}, "distance_loss_weight must be"),
    ({"steps": 5, "spacing": 0.0}, "spacing must be a finite number > 0 m"),
    ({"steps": 5, "seed": -1}, "seed must be an integer >= 0"),
    ({"steps": 5, "device": "gpu"}, "device must be a torch device"),
    ({"steps": 5, "num_threads": 0}, "num_threads must be an integer >= 1"),
    ({"steps": 5, "num_workers": -1}, "num_workers must be an integer >= 0"),
    ({"steps": 5, "checkpoint_every": -1}, "checkpoint_every must be an integer >= 0"),
    ({"steps": 5, "log_every": 0}, "log_every must be an integer >= 1"),
    ({"steps": 5, "val_every": -1}, "val_every must be an integer >= 0"),
    ({"steps": 5, "progress": "no"}, "progress must be True or False"),
])
def test_validate_names_the_wrong_field(changes, message):
    with pytest.raises(TrainConfigError, match=message) as raised:
        TrainConfig(**changes).validate()
    assert isinstance(raised.value, ValueError)
    assert raised.value.field == (None if "exactly one" in message else next(
        name for name in TrainConfig.field_names() if message.startswith(name)))


def test_valid_configs():
    config = TrainConfig(steps=5)
    assert config.validate() is config
    TrainConfig(epochs=3, device="cuda:1", warmup_steps=0, checkpoint_every=0, val_every=0,
                spacing=0.25, distance_loss_weight=0.0, num_threads=1, progress=False).validate()


def test_dict_round_trip_and_unknown_fields(tmp_path):
    config = TrainConfig(steps=7, lr=3e-4, cache_dir=tmp_path / "features", device="cpu",
                         progress=False)
    assert config.cache_dir == str(tmp_path / "features")  # a path is kept as its string
    data = json.loads(json.dumps(config.to_dict()))
    assert TrainConfig.from_dict(data) == config
    assert TrainConfig.from_dict({"steps": 3}) == TrainConfig(steps=3)
    with pytest.raises(ValueError, match=r"unknown TrainConfig keys: \['learning_rate'\]"):
        TrainConfig.from_dict({"learning_rate": 1e-3})
    with pytest.raises(TypeError, match="unknown TrainConfig field"):
        config.replace(learning_rate=1e-3)
    assert config.replace(steps=9).steps == 9 and config.steps == 7
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.steps = 1


# ----------------------------------------------------------------------------------------------
# The flags: the same values as each CLI's own declarations before (copied here)


def old_train_parser():
    p = argparse.ArgumentParser()
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--epochs", type=int)
    g.add_argument("--steps", type=int)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--weight-decay", type=float, default=1e-6)
    p.add_argument("--warmup-steps", type=int, default=None)
    p.add_argument("--device", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--checkpoint-every", type=int, default=1000)
    p.add_argument("--spacing", type=float, default=None)
    p.add_argument("--num-workers", type=int, default=0)
    p.add_argument("--num-threads", type=int, default=None)
    p.add_argument("--distance-loss-weight", type=float, default=None)
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--no-progress", action="store_true")
    return p


def old_train_config(args):
    """The keywords the old main() passed to train()."""
    values = {k: v for k, v in vars(args).items() if k != "no_progress"}
    return TrainConfig(**values, progress=not args.no_progress)


TRAIN_ARGVS = [
    ["--steps", "5"],
    ["--epochs", "2", "--no-progress"],
    ["--steps", "3000", "--batch-size", "64", "--lr", "3e-4", "--num-threads", "1",
     "--checkpoint-every", "500", "--val-every", "100"],
    ["--steps", "10", "--weight-decay", "0", "--warmup-steps", "2", "--device", "cpu", "--seed",
     "3", "--cache-dir", "/tmp/features", "--spacing", "0.25", "--num-workers", "2",
     "--distance-loss-weight", "0.01"],
]


@pytest.mark.parametrize("argv", TRAIN_ARGVS)
def test_train_flags_parse_as_before(argv):
    io = ["--bags", "a", "b", "--out", "ck.pt", "--val-bags", "v", "--init", "i.pt", "--resume"]
    args = train_cli.parse_args(io + argv)
    assert args.train_config == old_train_config(old_train_parser().parse_args(argv))
    assert (args.bags, args.out, args.val_bags, args.init, args.resume) == \
        (["a", "b"], "ck.pt", ["v"], "i.pt", True)


def test_train_cli_refuses_what_train_refuses(capsys):
    io = ["--bags", "a", "--out", "ck.pt"]
    for argv, message in ([[], "one of the arguments --epochs --steps is required"],
                          [["--steps", "1", "--epochs", "1"], "not allowed with"],
                          [["--steps", "0"], "argument --steps: steps must be an integer >= 1"],
                          [["--steps", "5", "--batch-size", "0"], "argument --batch-size"],
                          [["--steps", "5", "--lr", "0"], "argument --lr: lr must be"]):
        with pytest.raises(SystemExit) as raised:
            train_cli.parse_args(io + argv)
        assert raised.value.code == 2
        assert message in capsys.readouterr().err


def test_train_main_passes_the_config(monkeypatch):
    calls = []
    monkeypatch.setattr(train_cli, "train", lambda *a, **k: calls.append((a, k)))
    assert train_cli.main(["--bags", "a", "--out", "o.pt", "--steps", "4", "--lr", "2e-4",
                           "--val-bags", "v", "--config", "cpu"]) == 0
    (positional, keywords), = calls
    assert positional == ("cpu", ["a"], "o.pt", TrainConfig(steps=4, lr=2e-4))
    assert keywords == {"init": None, "init_changes": {}, "init_fresh": (), "resume": False,
                        "val_bags": ["v"], "policy_class": DifNavPolicy, "prepare_records": None,
                        "robot_bags": RobotBagOptions()}


def old_rounds_train_flags(argv):
    """The training flags `dagger run/pipeline` declared before, and the settings they gave."""
    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-threads", type=int, default=None)
    p.add_argument("--lr", type=float, default=1e-4)
    return p.parse_args(argv)


@pytest.mark.parametrize("argv", [
    [], ["--steps", "300", "--lr", "3e-4", "--num-threads", "1", "--seed", "4"],
    ["--device", "cpu"], ["--device", "cuda"]])
def test_dagger_flags_parse_as_before_but_device_defaults_to_auto(argv):
    old = old_rounds_train_flags(argv)
    for command in (["run", "--init", "bc.pt", "--out", "o"], ["pipeline", "--out", "o"]):
        args = dagger_protocol.parse_args(command + argv)
        config = dagger_protocol.rounds_config_from_args(
            args, **dagger_protocol.pipeline_rounds(args))
        expected = TrainConfig(steps=old.steps, lr=old.lr, num_threads=old.num_threads,
                               seed=old.seed,
                               # Was "cpu": now as train and ablations, cuda when available.
                               device=old.device if "--device" in argv else None)
        assert config.train == expected
        assert config.seed == old.seed


def test_dagger_exposes_the_other_training_flags_but_epochs():
    args = dagger_protocol.parse_args(["run", "--init", "bc.pt", "--out", "o", "--batch-size",
                                       "8", "--warmup-steps", "10", "--cache-dir", "/tmp/f",
                                       "--no-progress"])
    train = dagger_protocol.rounds_config_from_args(args).train
    assert (train.batch_size, train.warmup_steps, train.cache_dir, train.progress) == \
        (8, 10, "/tmp/f", False)
    for refused in (["--epochs", "2"], ["--val-every", "5"]):
        with pytest.raises(SystemExit):
            dagger_protocol.parse_args(["run", "--init", "bc.pt", "--out", "o", *refused])


def test_ablation_flags_parse_as_before():
    args = ablations.parse_args(["--out", "o"])
    assert train_config_from_args(args, ablations.ABLATION_TRAIN_DEFAULTS) == TrainConfig(steps=6000)
    args = ablations.parse_args(["--out", "o", "--steps", "600", "--lr", "3e-4", "--num-threads",
                                 "1", "--device", "cpu", "--seed", "2"])
    assert train_config_from_args(args) == TrainConfig(steps=600, lr=3e-4, num_threads=1,
                                                       device="cpu", seed=2)
    with pytest.raises(SystemExit):
        ablations.parse_args(["--out", "o", "--steps", "0"])
    with pytest.raises(SystemExit):  # not an ablation flag: it would not enter the models' digest
        ablations.parse_args(["--out", "o", "--batch-size", "8"])


def test_the_helper_refuses_inconsistent_declarations():
    with pytest.raises(ValueError, match="cannot default"):
        add_train_arguments(argparse.ArgumentParser(), TrainConfig(steps=3))
    with pytest.raises(ValueError, match="unknown TrainConfig field"):
        add_train_arguments(argparse.ArgumentParser(), fields=("steps", "learning_rate"))
    with pytest.raises(ValueError, match="help for undeclared"):
        add_train_arguments(argparse.ArgumentParser(), fields=("steps",), help_texts={"lr": "x"})
    parser = argparse.ArgumentParser()
    add_train_arguments(parser, {"steps": 10, "lr": 5e-4}, fields=("steps", "lr"))
    assert train_config_from_args(parser.parse_args([])) == TrainConfig(steps=10, lr=5e-4)
    assert train_config_from_args(parser.parse_args(["--lr", "1e-3"]), batch_size=4) == \
        TrainConfig(steps=10, lr=1e-3, batch_size=4)


# ----------------------------------------------------------------------------------------------
# train() takes a TrainConfig; its keywords still work


def test_train_takes_a_config_and_keyword_overrides(tmp_path):
    with pytest.raises(ValueError, match="exactly one of epochs or steps"):
        train_module.train("cpu", [tmp_path], tmp_path / "x.pt", TrainConfig(steps=2), epochs=1)
    with pytest.raises(ValueError, match="batch_size must be"):
        train_module.train("cpu", [tmp_path], tmp_path / "x.pt", TrainConfig(steps=2, batch_size=0))
    with pytest.raises(TypeError, match="unknown TrainConfig field"):
        train_module.train("cpu", [tmp_path], tmp_path / "x.pt", steps=2, learning_rate=1e-3)


def test_train_round_passes_its_settings(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(train_module, "train", lambda *a, **k: calls.append((a, k)) or a[2])
    settings = TrainConfig(steps=3, lr=2e-4)
    out = rounds.train_round([tmp_path / "a", "b"], tmp_path / "ck.pt", tmp_path / "bc.pt", None,
                             settings)
    assert out == tmp_path / "ck.pt"
    assert calls == [((None, [str(tmp_path / "a"), "b"], str(tmp_path / "ck.pt"), settings),
                      {"init": str(tmp_path / "bc.pt")})]
    assert isinstance(out, Path)
