"""The paper's protocol (experiments.paper): its dataset split, its plan of steps, resuming, and
the tables and plot it writes. The steps' commands are recorded, not run (each is tested where
it lives: make_dataset, in-process collect/eval, train)."""

import gzip
import json
from pathlib import Path

import pytest

from difnav_policy.experiments import paper
from difnav_policy.experiments.paper import CATEGORIES, PaperProtocol


def write_split(dataset: Path, split: str, episodes: list[dict]) -> None:
    folder = dataset / "episodes" / split
    folder.mkdir(parents=True, exist_ok=True)
    with gzip.open(folder / f"{split}.json.gz", "wt") as f:
        json.dump({"episodes": episodes}, f)


def fake_dataset(dataset: Path, routes: int = 8, val_routes: int = 3, instructions: int = 3) -> None:
    def episodes(split, n, offset):
        out = []
        for category in CATEGORIES:
            for r in range(n):
                for i in range(instructions):
                    out.append({"episode_id": f"{split}-{category}-{r}-{i}",
                                "trajectory_id": f"{split}-{category}-{r}", "scene_category": category})
        return out
    write_split(dataset, "train", episodes("train", routes, 0))
    write_split(dataset, "val_seen", episodes("val_seen", val_routes, 100))
    (dataset / "dataset.json").write_text("{}")


class Recorder(paper.Runner):
    """A Runner whose steps write the outputs the real commands write, and record their calls."""

    def __init__(self, out, threads=1):
        super().__init__(out, threads)
        self.calls = []

    def call(self, name, module, args):
        self.calls.append((name, module, args))
        out = Path(args[args.index("--out") + 1])
        if module == paper.IN_PROCESS and args[0] == "collect":
            out.mkdir(parents=True, exist_ok=True)
            (out / "collect_summary.json").write_text("{}")
        elif module == paper.IN_PROCESS:
            out.mkdir(parents=True, exist_ok=True)
            sr = 10.0 * (len(self.calls) % 10)
            summary = {"episodes": 3, "routes": 1, "SR": sr, "SR_low": max(0, sr - 20), "SR_high": min(100, sr + 20),
                       "OSR": sr + 5, "SPL": sr - 1, "NE": 2.0, "Coll.": 1.5}
            (out / "summary.json").write_text(json.dumps({"summary": {"all": summary}}))
        elif module == paper.TRAIN:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(b"checkpoint")


def run_plan(out, protocol, categories=CATEGORIES, only_alphas=(), runner=None):
    runner = runner or Recorder(out)
    for _, step in paper.plan(out, protocol, categories, only_alphas, runner=runner):
        step()
    return runner


@pytest.fixture
def run_dir(tmp_path):
    fake_dataset(tmp_path / "dataset")
    return tmp_path


def test_protocol_validate_names_the_field():
    with pytest.raises(ValueError, match="holdout_routes"):
        PaperProtocol(train_routes=4, holdout_routes=4).validate()
    with pytest.raises(ValueError, match="alpha"):
        PaperProtocol(ablation_alphas=(1.5,)).validate()
    with pytest.raises(ValueError, match="ablation categories"):
        PaperProtocol(ablation_categories=("kitchen",)).validate()
    PaperProtocol().validate()


def test_dataset_arguments_are_one_scene_per_category_and_seeded():
    args = paper.make_dataset_args(PaperProtocol(seed=7, train_routes=50, val_routes=16), Path("/d"))
    assert args[args.index("--scenes-per-category") + 1] == "1"
    assert args[args.index("--unseen-scenes-per-category") + 1] == "0"
    assert args[args.index("--val-episodes-per-scene") + 1] == "16"
    assert args[args.index("--seed") + 1] == "7"


def test_held_out_routes_are_whole_routes_never_trained_on(run_dir):
    protocol = PaperProtocol(train_routes=8, holdout_routes=2)
    ids = paper.episode_ids(run_dir / "dataset", protocol)
    for category in CATEGORIES:
        parts = ids[category]
        route = lambda i: i.rsplit("-", 1)[0]
        assert len({route(i) for i in parts["holdout"]}) == 2
        assert not {route(i) for i in parts["holdout"]} & {route(i) for i in parts["train"]}
        assert len(parts["train"]) == 6 * 3 and len(parts["val_seen"]) == 3 * 3
        assert len(parts["val_seen_routes"]) == 3 and all(category in i for i in parts["val_seen_routes"])
    assert paper.episode_ids(run_dir / "dataset", protocol) == ids  # the seed fixes the choice


def test_plan_runs_the_papers_recipe_in_order(run_dir):
    protocol = PaperProtocol(train_routes=8, holdout_routes=2, rounds=2, round_episodes=4,
                             ablation_alphas=(0.5,), ablation_categories=("stairs",))
    runner = run_plan(run_dir, protocol)
    names = [name for name, _, _ in runner.calls]
    for category in CATEGORIES:
        mine = [n for n in names if n.startswith(category)]
        assert mine[:2] == [f"{category}_expert", f"{category}_bc"]
        assert mine.index(f"{category}_alpha_0.10_round_1_collect") < mine.index(f"{category}_alpha_0.10_round_2_collect")
        assert (f"{category}_alpha_0.50_final" in mine) == (category == "stairs")
    calls = {name: args for name, _, args in runner.calls}
    expert = calls["open_area_expert"]
    assert expert[expert.index("--alpha") + 1] == "1.0" and "--checkpoint" not in expert
    collect = calls["open_area_alpha_0.10_round_2_collect"]
    assert collect[collect.index("--alpha") + 1] == "0.1"
    assert collect[collect.index("--checkpoint") + 1].endswith("alpha_0.10/round_1/checkpoint.pt")
    # each round fine-tunes the previous checkpoint on the demonstrations and every round so far
    train = calls["open_area_alpha_0.10_round_2_train"]
    assert train[train.index("--init") + 1].endswith("alpha_0.10/round_1/checkpoint.pt")
    bags = train[train.index("--bags") + 1:train.index("--out")]
    assert [Path(b).name for b in bags] == ["expert", "bags", "bags"]
    assert train[train.index("--distance-loss-weight") + 1] == "0.0001"
    bc = calls["open_area_bc"]
    assert "--init" not in bc and bc[bc.index("--config") + 1].endswith("paper_cpu.json")
    rounds = [(run_dir / "open_area" / "alpha_0.10" / f"round_{r}" / "episode_ids.txt").read_text().split()
              for r in (1, 2)]
    assert len(rounds[0]) == 4 and not set(rounds[0]) & set(rounds[1])
    held = set((run_dir / "ids" / "open_area_holdout.txt").read_text().split())
    assert not held & set(rounds[0] + rounds[1])


def test_a_finished_run_reruns_nothing_and_an_interrupted_training_resumes(run_dir):
    protocol = PaperProtocol(train_routes=8, holdout_routes=2, rounds=1, round_episodes=2, ablation_alphas=())
    run_plan(run_dir, protocol, ("open_area",))
    again = run_plan(run_dir, protocol, ("open_area",))
    assert again.calls == []
    (run_dir / "open_area" / "bc.done").unlink()  # killed after an intermediate checkpoint
    again = run_plan(run_dir, protocol, ("open_area",))
    assert [name for name, _, _ in again.calls] == ["open_area_bc"]
    assert "--resume" in again.calls[0][2]


def test_only_alphas_runs_the_ablation_beside_the_main_rounds(run_dir):
    protocol = PaperProtocol(train_routes=8, holdout_routes=2, rounds=1, round_episodes=2)
    runner = run_plan(run_dir, protocol, ("narrow_space",), only_alphas=(0.75,))
    names = {name for name, _, _ in runner.calls}
    assert "narrow_space_alpha_0.75_final" in names
    assert "narrow_space_alpha_0.75_final_val_seen" in names
    assert not any("alpha_0.10" in n for n in names)
    # the ablation measures its final model only (the paper's table); the rounds of the main
    # alpha are measured one by one
    assert not any(n.startswith("narrow_space_alpha_0.75_round_") and n.endswith("val_seen") for n in names)
    main = run_plan(run_dir, protocol, ("narrow_space",), only_alphas=(0.10,))
    assert "narrow_space_alpha_0.10_round_1_val_seen" in {name for name, _, _ in main.calls}


def test_report_writes_both_tables_beside_the_paper_and_a_plot(run_dir):
    protocol = PaperProtocol(train_routes=8, holdout_routes=2, rounds=2, round_episodes=2, ablation_alphas=(0.25,),
                             ablation_categories=("open_area",))
    run_plan(run_dir, protocol)
    text = paper.write_report(run_dir, protocol)
    assert "| open_area |" in text and "90.5" in text and "93.3" in text  # Table 1's numbers beside
    assert "83.3" in text and "21.0" in text and "76.2" in text  # the DAgger table's
    rows = (run_dir / "results.csv").read_text().splitlines()
    # BC + 2 rounds + final per category, and the ablation's 2 rounds + final
    assert len(rows) == 1 + 3 * 4 + 1  # header, BC + 2 rounds + final per category, the ablation's final
    assert (run_dir / "sr_per_round.png").stat().st_size > 1000


def test_report_of_a_run_not_started_says_so(tmp_path):
    text = paper.write_report(tmp_path, PaperProtocol())
    assert text.count("not run yet") == 3


def test_main_only_runs_the_main_alpha_and_excludes_only_alphas(tmp_path, capsys):
    from difnav_policy.cli.paper import main

    with pytest.raises(SystemExit):
        main(["run", "--out", str(tmp_path), "--main-only", "--only-alphas", "0.25"])
    assert "exclude each other" in capsys.readouterr().err


def test_cli_rejects_bad_settings_with_a_message(capsys):
    from difnav_policy.cli.paper import main
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--out", "/tmp/x", "--train-routes", "3", "--holdout-routes", "5"])
    assert exit_.value.code == 2
    assert "holdout_routes" in capsys.readouterr().err


def test_paper_table_measures_each_bundled_checkpoint_afresh(run_dir, capsys):
    checkpoints = run_dir / "checkpoints"
    checkpoints.mkdir()
    (checkpoints / "open_area.pt").write_bytes(b"x")
    (checkpoints / "stairs.pt").write_bytes(b"x")
    protocol = PaperProtocol(train_routes=8, holdout_routes=2)

    class TableRecorder(Recorder):
        def call(self, name, module, args):
            super().call(name, module, args)
            out = Path(args[args.index("--out") + 1])
            (out / "episodes.csv").write_text(f"episode_id,success\n{name}-1,1\n{name}-2,0\n")

    runner = TableRecorder(run_dir)
    assert paper.table(run_dir, protocol, checkpoints, runner=runner) == 0
    evaluated = [args[args.index("--checkpoint") + 1] for _, _, args in runner.calls]
    assert sorted(Path(c).name for c in evaluated) == ["open_area.pt", "stairs.pt"]  # side by side
    assert all(args[args.index("--split") + 1] == "val_seen" for _, _, args in runner.calls)
    ids = runner.calls[0][2][runner.calls[0][2].index("--episode-ids") + 1]
    assert len(Path(ids).read_text().split()) == 9  # the whole val_seen of the scene
    lines = (run_dir / "episodes.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in lines[1:]] == \
        ["open_area-1", "open_area-2", "stairs-1", "stairs-2"]  # in category order
    text = capsys.readouterr().out
    assert "no checkpoint" in text and "93.3" in text
    runner = TableRecorder(run_dir)
    paper.table(run_dir, protocol, checkpoints, runner=runner)
    assert len(runner.calls) == 2  # measured again, not read from the last run


def test_paper_table_without_checkpoints_says_how_to_make_them(tmp_path, capsys):
    assert paper.table(tmp_path, PaperProtocol(), tmp_path / "none") == 2
    assert "reproduce_paper.sh" in capsys.readouterr().err
