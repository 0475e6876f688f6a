"""DAgger through the real graph: expert demonstrations (alpha 1), policy rollouts with expert
labels (alpha 0), bags that train, and bags that survive a kill -9 of the recorder."""

import os
import signal


from difnav_policy.dagger.collect import collect, recording
from difnav_policy.data.bags import list_episode_bags, read_episode_bag
from difnav_policy.episodes import select_episodes
from difnav_policy.graph.runner import EpisodeRunner
from difnav_policy.graph.stack import Stack, wait_for

OBSERVATION = {"num_views": 12, "height": 32, "width": 32, "max_depth": 10.0, "oracle_radius": 0.5}


def train_ids(dataset, n):
    _, episodes = select_episodes(dataset, "train", None, n)
    return [e.episode_id for e in episodes]


def test_alpha_one_records_expert_demonstrations_that_succeed(tiny_dataset, tmp_path):
    runs, failures, _ = collect(tiny_dataset, "train", train_ids(tiny_dataset, 2), tmp_path / "bags",
                                1.0, None, tmp_path, observation=OBSERVATION, max_steps=60, timeout=120)
    assert not failures and len(runs) == 2
    assert all(run.result["success"] for run in runs), [r.result for r in runs]
    bags = list_episode_bags(tmp_path / "bags")
    assert len(bags) == 2
    for bag in bags:
        record = read_episode_bag(bag)
        assert record.complete and record.result is not None and record.instruction
        assert record.decisions and all(d.label_valid and d.expert_executed for d in record.decisions)
        assert record.decisions[-1].executed_stop
        assert record.decisions[0].rgb.shape == (12, 32, 32, 3)


def test_alpha_zero_runs_the_policy_with_expert_labels(tiny_dataset, tiny_checkpoint, tmp_path):
    runs, failures, _ = collect(tiny_dataset, "train", train_ids(tiny_dataset, 1), tmp_path / "bags",
                                0.0, tiny_checkpoint, tmp_path, observation=OBSERVATION, max_steps=4, timeout=120)
    assert not failures and len(runs) == 1
    record = read_episode_bag(list_episode_bags(tmp_path / "bags")[0])
    assert record.decisions
    assert not any(d.expert_executed for d in record.decisions)
    assert all(d.label_valid for d in record.decisions)
    # The policy's proposal is what was executed.
    for d in record.decisions:
        if not d.executed_stop:
            assert (d.executed_waypoint == d.policy_waypoint).all()


def test_kill_9_of_the_recorder_leaves_earlier_bags_readable(tiny_dataset, tmp_path):
    ids = train_ids(tiny_dataset, 2)
    bag_dir = tmp_path / "bags"
    with Stack(tmp_path / "logs") as stack:
        stack.start("simulator", "difnav_sim", "simulator", params={
            "dataset": str(tiny_dataset), "split": "train", "auto_start": False, "width": 32,
            "height": 32, "max_steps": 60})
        expert = stack.start("dagger_expert", "difnav_policy", "dagger_expert", params={
            "alpha": 1.0, "expert_only": True, "bag_dir": str(bag_dir)})
        runner = EpisodeRunner("kill_test_runner")
        try:
            runner.wait_ready(120, liveness=stack.check, navigator=False)
            runner.run(ids[0], "train", timeout=300, liveness=stack.check)
            assert wait_for(lambda: len(list_episode_bags(bag_dir)) == 1, 30)
            # Start the second episode and kill the recorder while it records.
            request = runner.StartEpisode.Request(episode_id=ids[1], split="train")
            runner.start_client.call_async(request)
            # Kill as soon as the recorder has its bag open (the episode lasts a few 100 ms).
            assert wait_for(lambda: any(p.name.endswith(".partial") for p in bag_dir.iterdir()),
                            30, interval=0.002)
            os.killpg(expert.process.pid, signal.SIGKILL)
            expert.process.wait()
        finally:
            runner.close()
    bags = list_episode_bags(bag_dir)
    assert len(bags) == 1, "the killed episode's bag must be skipped"
    record = read_episode_bag(bags[0])
    assert record.complete and record.result["success"]
    partial = [p for p in bag_dir.iterdir() if p.name.endswith(".partial")]
    assert partial, "the interrupted bag is left clearly marked as partial"


def test_bags_round_trip_into_the_training_dataset(tiny_dataset, tmp_path):
    from difnav_policy.data.samples import build_samples
    from difnav_policy.model import DifNavConfig

    collect(tiny_dataset, "train", train_ids(tiny_dataset, 1), tmp_path / "bags", 1.0, None,
            tmp_path, observation=OBSERVATION, max_steps=60, timeout=120)
    record = read_episode_bag(list_episode_bags(tmp_path / "bags")[0])
    samples = build_samples([record], DifNavConfig.preset("cpu", rgb_hw=(32, 32), depth_hw=(32, 32)))
    assert len(samples) == len(record.decisions)
    # Every target is an expert waypoint at most the oracle radius away, in the agent frame.
    for sample in samples:
        assert (sample.action ** 2).sum(-1).max() ** 0.5 <= 0.5 + 1e-3


def test_simulator_death_mid_episode_is_survived(tiny_dataset, tmp_path):
    """The simulator is killed during an episode: the expert closes that bag, the orchestrator
    restarts the simulator and runs the episode again; every bag stays readable."""
    import threading

    from difnav_policy.graph.runner import run_episodes

    _, episodes = select_episodes(tiny_dataset, "train", None, 2)
    bag_dir = tmp_path / "bags"
    with Stack(tmp_path / "logs") as stack:
        stack.start("simulator", "difnav_sim", "simulator", params={
            "dataset": str(tiny_dataset), "split": "train", "auto_start": False, "width": 32,
            "height": 32, "max_steps": 60})
        stack.start("dagger_expert", "difnav_policy", "dagger_expert", params={
            "alpha": 1.0, "expert_only": True, "bag_dir": str(bag_dir), "watchdog": 2.0})

        def kill_during_second_episode():
            if wait_for(lambda: len(list_episode_bags(bag_dir)) >= 1 and any(
                    p.name.endswith(".partial") for p in bag_dir.iterdir()), 120, interval=0.002):
                simulator = stack.processes["simulator"]
                os.killpg(simulator.process.pid, signal.SIGKILL)

        killer = threading.Thread(target=kill_during_second_episode, daemon=True)
        killer.start()
        runs, failures = run_episodes(stack, episodes, "train", 120, "faults",
                                      lambda: stack.processes["simulator"].restart(),
                                      navigator=False)
        killer.join(5)
        assert wait_for(lambda: not recording(bag_dir), 15)
    assert stack.processes["simulator"].restarts == 1
    assert not failures and [r.episode_id for r in runs] == [e.episode_id for e in episodes]
    assert all(r.result["success"] for r in runs)
    records = [read_episode_bag(b) for b in list_episode_bags(bag_dir)]
    assert len(records) == 3, "the interrupted episode's bag is closed and kept"
    assert sum(r.result is None for r in records) == 1


def always_stopping_checkpoint(checkpoint, out):
    """The checkpoint with stop_threshold 1: its normalised distance (a sigmoid) is always
    below it, so the policy proposes STOP at every decision."""
    from dataclasses import replace

    from difnav_policy.checkpoint import load_checkpoint, save_checkpoint
    from difnav_policy.model import DifNavPolicy

    policy, extra = load_checkpoint(checkpoint)
    stopping = DifNavPolicy(replace(policy.config, stop_threshold=1.0))
    stopping.load_state_dict(policy.state_dict())
    return save_checkpoint(out, stopping, extra)


def test_an_expert_override_of_the_policy_stop_continues_the_episode(tiny_dataset, tiny_checkpoint,
                                                                      tmp_path):
    # The policy stops at every decision; with alpha 0.5 the expert replaces about half of those
    # stops by its waypoint, and the navigator must go on deciding until a stop is executed.
    checkpoint = always_stopping_checkpoint(tiny_checkpoint, tmp_path / "stopping.pt")
    runs, failures, _ = collect(tiny_dataset, "train", train_ids(tiny_dataset, 2), tmp_path / "bags",
                                0.5, checkpoint, tmp_path, observation=OBSERVATION, max_steps=30,
                                timeout=60)
    assert not failures and len(runs) == 2, failures
    decisions = [d for bag in list_episode_bags(tmp_path / "bags") for d in read_episode_bag(bag).decisions]
    assert all(d.policy_stop for d in decisions)
    overridden = [d for d in decisions if d.expert_executed and not d.executed_stop]
    assert overridden, "with alpha 0.5 over several decisions the expert overrides some stop"
    assert all(run.result["end_reason"] == "stop" for run in runs)


def test_a_collection_ignores_a_leftover_simulator_on_the_same_domain(tiny_dataset, tmp_path):
    """A simulator of another run (here: serving another split, so an answer from it would fail
    the episode) stays on the user's domain; the collection runs on a private one."""
    from difnav_policy.graph.stack import private_domain_id

    current = os.environ.get("ROS_DOMAIN_ID", "0")
    assert all(private_domain_id(current, pid) != int(current) and 1 <= private_domain_id(current, pid) <= 100
               for pid in range(300))
    with Stack(tmp_path / "foreign_logs") as foreign:
        assert foreign.domain_id is None
        foreign.start("simulator", "difnav_sim", "simulator", params={
            "dataset": str(tiny_dataset), "split": "val_seen", "auto_start": False, "width": 32,
            "height": 32, "max_steps": 60})
        assert wait_for(lambda: "serving" in foreign.processes["simulator"].tail(50), 60)
        runs, failures, _ = collect(tiny_dataset, "train", train_ids(tiny_dataset, 1), tmp_path / "bags",
                                    1.0, None, tmp_path, observation=OBSERVATION, max_steps=60, timeout=120)
        foreign.check()  # the leftover simulator is untouched and still running
        foreign_log = foreign.processes["simulator"].tail(200)
    assert not failures and len(runs) == 1 and runs[0].result["success"]
    assert len(list_episode_bags(tmp_path / "bags")) == 1
    assert f"episode {runs[0].episode_id} in" not in foreign_log, foreign_log


def test_the_graph_and_the_in_process_collectors_give_the_same_labels(tiny_dataset, tmp_path):
    """`dagger collect` (the ROS graph) and `in_process collect` (the same cores in one
    process) on the same expert episodes: the same decisions, poses and expert labels."""
    import numpy as np

    from difnav_policy.cli.in_process import main as in_process

    ids = train_ids(tiny_dataset, 2)
    _, failures, _ = collect(tiny_dataset, "train", ids, tmp_path / "graph", 1.0, None, tmp_path,
                             observation=OBSERVATION, max_steps=60, timeout=120)
    assert not failures
    ids_file = tmp_path / "ids.txt"
    ids_file.write_text("\n".join(ids) + "\n")
    assert in_process(["collect", "--dataset", str(tiny_dataset), "--split", "train",
                       "--episode-ids", str(ids_file), "--alpha", "1", "--width", "32",
                       "--max-steps", "60", "--out", str(tmp_path / "in_process")]) == 0

    def records(folder):
        return {r.episode_id: r for r in map(read_episode_bag, list_episode_bags(folder))}

    graph, local = records(tmp_path / "graph"), records(tmp_path / "in_process")
    assert sorted(graph) == sorted(local) == sorted(ids)
    for episode_id, record in graph.items():
        other = local[episode_id].decisions
        assert len(record.decisions) == len(other), episode_id
        for a, b in zip(record.decisions, other):
            np.testing.assert_allclose(a.pose, b.pose, atol=1e-4)
            np.testing.assert_allclose(a.expert_waypoint, b.expert_waypoint, atol=1e-4)
            assert a.expert_stop == b.expert_stop
            assert abs(a.expert_geodesic_distance - b.expert_geodesic_distance) < 1e-3
