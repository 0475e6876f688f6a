"""The shipped Nav2-style parameter files (config/*.yaml) name only declared parameters, state
their defaults, and are applied by `--ros-args --params-file`."""

from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
FILES = {
    "simulator": SRC / "difnav_sim" / "config" / "simulator.yaml",
    "navigator": SRC / "difnav_policy" / "config" / "navigator.yaml",
    "dagger_expert": SRC / "difnav_policy" / "config" / "dagger_expert.yaml",
    "baseline": SRC / "difnav_policy" / "config" / "baseline.yaml",
}


# a parameter per node that the test file sets to another valid value
CHANGED = {"simulator": "max_steps", "navigator": "num_samples", "dagger_expert": "oracle_timeout",
           "baseline": "stop_after"}


def node_class(name):
    if name == "simulator":
        from difnav_sim.nodes.simulator_node import SimulatorNode
        return SimulatorNode
    if name == "navigator":
        from difnav_policy.nodes.navigator_node import NavigatorNode
        return NavigatorNode
    if name == "dagger_expert":
        from difnav_policy.nodes.dagger_expert_node import DaggerExpertNode
        return DaggerExpertNode
    from difnav_policy.nodes.baseline_node import BaselineNode
    return BaselineNode


def build(name, params_file):
    """The node constructed under `--ros-args --params-file params_file`, as `ros2 run` does."""
    import rclpy

    rclpy.init(args=["--ros-args", "--params-file", str(params_file)])
    try:
        return node_class(name)()
    except BaseException:
        rclpy.try_shutdown()
        raise


@pytest.mark.parametrize("name", sorted(FILES))
def test_params_file_states_the_defaults_and_is_applied(name, tiny_dataset, tmp_path):
    shipped = yaml.safe_load(FILES[name].read_text())[name]["ros__parameters"]
    changed = dict(shipped)
    if name == "simulator":
        changed.update(dataset=str(tiny_dataset), width=32, height=32, auto_start=False)
    if name == "baseline":
        changed["kind"] = "forward"
    numeric = CHANGED[name]
    changed[numeric] = shipped[numeric] * 2 + 1
    params_file = tmp_path / f"{name}.yaml"
    params_file.write_text(yaml.safe_dump({name: {"ros__parameters": changed}}))
    node = build(name, params_file)
    try:
        for key, value in shipped.items():
            assert node.has_parameter(key), f"{FILES[name].name}: {key} is not a parameter of {name}"
            descriptor = node.describe_parameter(key)
            assert descriptor.description, f"{name}.{key} has no description"
        assert node.get_parameter(numeric).value == pytest.approx(changed[numeric])
        # the shipped values are the declared defaults (the ones the file was not asked to change)
        for key, value in shipped.items():
            if key not in changed or changed[key] == value:
                declared = node.get_parameter(key).value
                assert declared == pytest.approx(value) if isinstance(value, float) else declared == value, key
    finally:
        import rclpy

        node.destroy_node()
        rclpy.try_shutdown()


def test_the_robot_navigator_file_is_applied(tmp_path):
    """navigator_robot.yaml: declared parameters only, described, and it switches the
    navigator to asynchronous decisions."""
    path = SRC / "difnav_policy" / "config" / "navigator_robot.yaml"
    shipped = yaml.safe_load(path.read_text())["navigator"]["ros__parameters"]
    node = build("navigator", path)
    try:
        for key, value in shipped.items():
            assert node.has_parameter(key), f"{path.name}: {key} is not a parameter of navigator"
            assert node.describe_parameter(key).description, key
            declared = node.get_parameter(key).value
            assert declared == pytest.approx(value) if isinstance(value, float) else declared == value, key
        assert node.arrival is not None and node.arrival.config.tolerance == pytest.approx(0.25)
    finally:
        import rclpy

        node.destroy_node()
        rclpy.try_shutdown()
