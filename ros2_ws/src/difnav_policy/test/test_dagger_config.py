"""DaggerConfig: run_rounds, `dagger pipeline` and the ablations' DAgger variants take one config
object (with a TrainConfig) instead of an argparse Namespace; no ROS graph is started (collection,
training and evaluation are stand-ins recording their calls)."""

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from difnav_policy.dagger import rounds
from difnav_policy.dagger.rounds import ROUND_TRAIN_DEFAULTS
from difnav_policy.experiments import ablations, dagger_protocol
from difnav_policy.experiments.dagger_protocol import DaggerConfig, run_rounds
from difnav_policy.training.config import TrainConfig

from test_train_config import field_docs


@pytest.fixture
def fake_protocol(monkeypatch, tmp_path):
    """collect, train_round, evaluate and the episode list of the protocol and of its rounds
    (dagger.rounds.run_round), recording their calls."""
    calls = {"collect": [], "train": [], "evaluate": []}

    def fake_collect(dataset, split, ids, bag_dir, alpha, checkpoint, out_dir, **options):
        bag_dir.mkdir(parents=True, exist_ok=True)
        calls["collect"].append({"ids": ids, "alpha": alpha, "checkpoint": checkpoint,
                                 "bag_dir": bag_dir, **options})
        return [], [], 1.0

    def fake_train_round(bag_dirs, out, init, config, settings):
        calls["train"].append({"bags": [Path(b) for b in bag_dirs], "out": out, "init": init,
                               "config": config, "settings": settings})
        return Path(out)

    def fake_evaluate(checkpoint, dataset, split, out_dir, **options):
        calls["evaluate"].append({"checkpoint": checkpoint, "split": split, **options})
        return {"all": {"SR": 50.0, "SPL": 40.0, "NE": 1.0}}

    for module in (rounds, dagger_protocol):
        monkeypatch.setattr(module, "collect", fake_collect)
        monkeypatch.setattr(module, "train_round", fake_train_round)
    monkeypatch.setattr(dagger_protocol, "evaluate", fake_evaluate)
    monkeypatch.setattr(dagger_protocol, "select_episodes", lambda dataset, split, *a: (
        None, [SimpleNamespace(episode_id=str(i)) for i in range(5)]))
    return calls


def test_every_field_is_documented():
    assert list(field_docs(DaggerConfig)) == [f for f in DaggerConfig.__dataclass_fields__]


def test_validation():
    base = DaggerConfig(init="bc.pt", out="o")
    assert base.validate() is base and base.train == ROUND_TRAIN_DEFAULTS == TrainConfig(steps=2000)
    assert isinstance(base.init, Path) and base.bags == ()
    for changes, message in (({"alpha": 1.5}, "alpha must be within"),
                             ({"rounds": -1}, "rounds must be"), ({"episodes": 0}, "episodes must"),
                             ({"alpha": 0.5, "alpha_decay": 1.5, "rounds": 3}, "above 1"),
                             ({"alpha_decay": -1.0}, "alpha_decay"),
                             ({"train": TrainConfig()}, "exactly one of epochs or steps"),
                             ({"train": TrainConfig(steps=5, lr=0.0)}, "lr must be")):
        with pytest.raises(ValueError, match=message):
            DaggerConfig(init="bc.pt", out="o", **changes).validate()


def test_run_rounds_collects_aggregates_fine_tunes_and_evaluates(fake_protocol, tmp_path):
    settings = TrainConfig(steps=30, lr=3e-4, num_threads=1, batch_size=8)
    config = DaggerConfig(init=tmp_path / "bc.pt", out=tmp_path / "dagger", dataset=tmp_path,
                          bags=[str(tmp_path / "expert")], rounds=2, episodes=3, alpha=0.5,
                          alpha_decay=0.5, eval_per_category=1, seed=7, train=settings)
    last = run_rounds(config)
    assert last == tmp_path / "dagger" / "round_2" / "checkpoint.pt"
    collected, trained = fake_protocol["collect"], fake_protocol["train"]
    assert [c["alpha"] for c in collected] == [0.5, 0.25]
    assert [c["seed"] for c in collected] == [8, 9]
    assert [c["checkpoint"] for c in collected] == [tmp_path / "bc.pt", trained[0]["out"]]
    assert sorted(collected[0]["ids"] + collected[1]["ids"][:2]) == ["0", "1", "2", "3", "4"]
    # Round r fine-tunes the previous checkpoint on every bag so far with seed + r.
    assert [t["settings"] for t in trained] == [settings.replace(seed=8), settings.replace(seed=9)]
    assert [t["init"] for t in trained] == [tmp_path / "bc.pt", trained[0]["out"]]
    assert trained[1]["bags"] == [tmp_path / "expert", tmp_path / "dagger" / "round_1" / "bags",
                                  tmp_path / "dagger" / "round_2" / "bags"]
    assert [e["checkpoint"] for e in fake_protocol["evaluate"]] == \
        [tmp_path / "bc.pt", trained[0]["out"], trained[1]["out"]]
    assert all(e["seed"] == 7 and e["per_category"] == 1 for e in fake_protocol["evaluate"])
    state = json.loads((tmp_path / "dagger" / "state.json").read_text())
    assert [r["round"] for r in state["rounds"]] == [0, 1, 2]
    # A rerun finds every round done.
    fake_protocol["train"].clear()
    assert run_rounds(config) == last and not fake_protocol["train"]


def test_dagger_run_command_builds_the_config(monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr(dagger_protocol, "run_rounds",
                        lambda config: seen.append(config) or Path("last.pt"))
    assert dagger_protocol.main(["run", "--dataset", str(tmp_path), "--init", "bc.pt",
                                 "--out", str(tmp_path), "--bags", "a", "--rounds", "2",
                                 "--episodes", "4", "--alpha", "0.25", "--steps", "50",
                                 "--lr", "2e-4", "--seed", "3"]) == 0
    assert seen == [DaggerConfig(init=Path("bc.pt"), out=tmp_path, dataset=tmp_path, bags=("a",),
                                 rounds=2, episodes=4, alpha=0.25, seed=3,
                                 train=TrainConfig(steps=50, lr=2e-4, seed=3))]


def test_dagger_pipeline_trains_bc_rounds_and_final_with_one_train_config(fake_protocol,
                                                                          monkeypatch, tmp_path):
    seen = []

    def fake_run_rounds(config):
        seen.append(config)
        return config.out / "round_1" / "checkpoint.pt"

    monkeypatch.setattr(dagger_protocol, "run_rounds", fake_run_rounds)
    monkeypatch.setattr(dagger_protocol.report, "markdown_table", lambda summary: "table")
    out = tmp_path / "pipe"
    assert dagger_protocol.main(["pipeline", "--dataset", str(tmp_path), "--out", str(out),
                                 "--rounds", "1", "--demo-episodes", "2", "--bc-steps", "40",
                                 "--final-steps", "20", "--steps", "10", "--lr", "5e-4",
                                 "--num-threads", "1", "--seed", "2"]) == 0
    shared = TrainConfig(steps=10, lr=5e-4, num_threads=1, seed=2)
    bc, final = fake_protocol["train"]
    assert (bc["out"], bc["init"], bc["config"], bc["settings"]) == \
        (out / "bc.pt", None, "cpu", shared.replace(steps=40))
    assert seen == [DaggerConfig(init=out / "bc.pt", out=out / "dagger", dataset=tmp_path,
                                 bags=(str(out / "bags" / "expert"),), rounds=1, seed=2,
                                 train=shared)]
    assert (final["out"], final["init"], final["settings"]) == \
        (out / "final.pt", out / "dagger" / "round_1" / "checkpoint.pt", shared.replace(steps=20))
    assert final["bags"] == [out / "bags" / "expert", out / "dagger" / "round_1" / "bags"]


def test_ablations_build_a_dagger_config_and_keep_their_model_digests(monkeypatch, tmp_path):
    monkeypatch.setattr(ablations, "select_episodes", lambda *a: (None, [SimpleNamespace(episode_id="0")]))
    args = ablations.parse_args(["--dataset", str(tmp_path), "--out", str(tmp_path / "study"),
                                 "--steps", "60", "--lr", "3e-4", "--rounds", "2",
                                 "--round-episodes", "4", "--round-steps", "30", "--num-threads",
                                 "1", "--seed", "5"])
    study = ablations.Study(args)
    trained, ran = [], []
    monkeypatch.setattr(ablations, "train_round", lambda *a: trained.append(a))
    monkeypatch.setattr(ablations, "run_rounds", lambda config: ran.append(config) or "last")
    config = study.base
    demos = tmp_path / "demos" / "obs" / "bags"
    # The digest of a model is that of the spec made before TrainConfig: models are found again.
    assert study.train_spec(config, demos) == {"config": config.to_dict(), "demos": "obs",
                                               "steps": 60, "seed": 5, "lr": 3e-4}
    assert study.dagger_model(config, demos, 0.25) == "last"
    (_, checkpoint, init, used_config, settings), = trained
    assert (init, used_config) == (None, config)
    assert settings == TrainConfig(steps=60, lr=3e-4, num_threads=1, seed=5)
    (rounds_config,) = ran
    assert rounds_config.train == settings.replace(steps=30)
    assert (rounds_config.init, rounds_config.bags, rounds_config.alpha, rounds_config.rounds,
            rounds_config.episodes, rounds_config.eval_per_category, rounds_config.seed) == \
        (checkpoint, (str(demos),), 0.25, 2, 4, 0, 5)
