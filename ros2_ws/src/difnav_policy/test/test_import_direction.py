"""Imports run one way: cli -> experiments -> dagger / evaluation -> graph -> core, and inside
the core model -> data -> training; the simulator's task modules import each other in one order;
no installed module imports the research tools (research/, outside the packages).

Every module's imports (lazy ones inside functions included, relative ones resolved) are read
with ast; nothing is imported. Layers of difnav_policy:
- cli/: the command lines of the library modules; may import anything, nothing imports them.
- experiments/: the studies (the DAgger protocol, the ablations); may import anything but cli.
- evaluation/ and dagger/: side by side; dagger never imports evaluation, so evaluation's use of
  the DAgger mixing rule (in_process) runs one way and the two never form a cycle.
- graph/: the process harness; imports neither evaluation, dagger, experiments nor the nodes.
- core: everything else (model, data, training, baselines, history, agent, checkpoint, ...); the
  node adapters may use the ROS-free DAgger cores (dagger.expert, dagger.mixing) and nothing else
  of the layers above. Inside it, CORE_ORDER: model imports neither data nor training (nor the
  agent, the checkpoint files or the nodes), data does not import training.
difnav_sim.tasks: TASK_ORDER; a task module imports only the task modules before it.
"""

import ast
import subprocess
import sys
import importlib.util
from pathlib import Path

import pytest

PACKAGE = "difnav_policy"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
UPPER = ("graph", "evaluation", "dagger", "experiments", "cli")
# Subpackage -> the difnav_policy subpackages its modules must not import.
FORBIDDEN = {
    "graph": {"evaluation", "dagger", "experiments", "nodes", "cli"},
    "evaluation": {"experiments", "cli"},
    "dagger": {"evaluation", "experiments", "cli"},
    "experiments": {"cli"},
    "cli": set(),
}
# What a core module may import of the layers above it.
CORE_ALLOWED = {"nodes": {"dagger.expert", "dagger.mixing"}}
# Inside the core: a module of one of these subpackages imports none of the later ones, nor
# CORE_ALSO_FORBIDDEN's (data -> training would close the circle training -> data -> training).
CORE_ORDER = ("model", "data", "training")
CORE_ALSO_FORBIDDEN = {"model": {"agent", "checkpoint", "nodes", "baselines"}, "data": {"agent", "nodes"}}
# difnav_sim.tasks, in import order: each module may import only those before it.
TASK_ORDER = ("episode", "metrics", "landmarks", "instructions", "dataset", "env")
RESEARCH = "research"  # the top-level research tools: never imported by an installed module


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    """Absolute names of the modules path imports (for `from X import a`: X.a as well, since a
    may be a submodule)."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def internal(module: str) -> str | None:
    """'difnav_policy.dagger.rounds' -> 'dagger.rounds'; None outside difnav_policy."""
    if module == PACKAGE or not module.startswith(PACKAGE + "."):
        return None
    return module[len(PACKAGE) + 1:]


MODULES = sorted(ROOT.rglob("*.py"))


def test_every_layer_exists():
    for layer in UPPER:
        assert (ROOT / layer / "__init__.py").is_file(), layer
    assert len(MODULES) > 30


def violations(path: Path, root: Path = ROOT) -> list[str]:
    """The difnav_policy modules path imports against the layering."""
    own = path.relative_to(root).parts
    layer = own[0] if len(own) > 1 else ""
    bad = []
    for module in sorted(imported_modules(path, root)):
        target = internal(module)
        if target is None:
            continue
        top = target.split(".")[0]
        if layer in FORBIDDEN:
            if top in FORBIDDEN[layer]:
                bad.append(module)
        elif top in UPPER:
            allowed = CORE_ALLOWED.get(layer, set())
            if not any(target == a or target.startswith(a + ".") for a in allowed):
                bad.append(module)
        elif layer in CORE_ORDER and (top in CORE_ORDER[CORE_ORDER.index(layer) + 1:]
                                      or top in CORE_ALSO_FORBIDDEN.get(layer, ())):
            bad.append(module)
    return bad


def research_imports(path: Path, root: Path) -> list[str]:
    return sorted(m for m in imported_modules(path, root) if m == RESEARCH or m.startswith(RESEARCH + "."))


def task_order_violations(path: Path, root: Path) -> list[str]:
    """The difnav_sim.tasks modules a task module imports that do not come before it in TASK_ORDER."""
    own = path.stem
    if own == "__init__":
        return []
    if own not in TASK_ORDER:
        return [f"{own} (not in TASK_ORDER)"]
    earlier = set(TASK_ORDER[:TASK_ORDER.index(own)])
    bad = []
    for module in sorted(imported_modules(path, root)):
        parts = module.split(".")
        if parts[:2] == ["difnav_sim", "tasks"] and len(parts) > 2 and parts[2] not in earlier:
            bad.append(module)
    return bad


SIM_ROOT = Path(importlib.util.find_spec("difnav_sim").origin).resolve().parent
TASK_MODULES = sorted((SIM_ROOT / "tasks").glob("*.py"))
SIM_MODULES = sorted(SIM_ROOT.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_one_way(path):
    assert violations(path) == [], f"{module_name(path)} imports against the layering"


@pytest.mark.parametrize("path", TASK_MODULES, ids=lambda p: p.name)
def test_the_simulators_task_modules_import_in_one_order(path):
    assert task_order_violations(path, SIM_ROOT) == [], \
        f"difnav_sim.tasks.{path.stem} imports against TASK_ORDER {TASK_ORDER}"


def test_no_installed_module_imports_the_research_tools():
    found = {}
    for root, paths in ((ROOT, MODULES), (SIM_ROOT, SIM_MODULES)):
        for path in paths:
            if research_imports(path, root):
                found[module_name(path, root)] = research_imports(path, root)
    assert found == {}


def test_the_checker_sees_relative_lazy_and_from_package_imports(tmp_path):
    root = tmp_path / PACKAGE
    for layer, text in (
            ("graph", "def f():\n    from ..evaluation import report\n"
                      "    from difnav_policy import dagger\n"),
            ("model", "import difnav_policy.experiments.ablations\n"),
            ("nodes", "from difnav_policy.dagger.expert import DaggerExpert\n"
                      "from ..graph import stack\n")):
        (root / layer).mkdir(parents=True)
        (root / layer / "m.py").write_text(text)
    assert violations(root / "graph" / "m.py", root) == [
        "difnav_policy.dagger", "difnav_policy.evaluation", "difnav_policy.evaluation.report"]
    assert violations(root / "model" / "m.py", root) == ["difnav_policy.experiments.ablations"]
    assert violations(root / "nodes" / "m.py", root) == ["difnav_policy.graph",
                                                         "difnav_policy.graph.stack"]
    (root / "data" / "m.py").parent.mkdir()
    (root / "data" / "m.py").write_text("def f():\n    from ..training.train import train\n")
    assert violations(root / "data" / "m.py", root) == ["difnav_policy.training.train",
                                                        "difnav_policy.training.train.train"]
    sim = tmp_path / "difnav_sim"
    (sim / "tasks").mkdir(parents=True)
    (sim / "tasks" / "landmarks.py").write_text("def f():\n    from .dataset import split_path\n"
                                                "from .episode import load_r2r\n")
    assert task_order_violations(sim / "tasks" / "landmarks.py", sim) == [
        "difnav_sim.tasks.dataset", "difnav_sim.tasks.dataset.split_path"]
    (sim / "tasks" / "m.py").write_text("import research.stops\n")
    assert research_imports(sim / "tasks" / "m.py", sim) == ["research.stops"]


def test_the_process_harness_takes_the_qos_profiles_from_their_home():
    runner = imported_modules(ROOT / "graph" / "runner.py")
    assert "difnav_common.qos" in runner


ROBOT_NODES = ("difnav_policy.nodes.navigator_node", "difnav_policy.nodes.panorama_assembler_node",
               "difnav_policy.nodes.waypoint_follower_node")


def test_the_robot_nodes_import_with_the_simulator_absent():
    """A robot installs difnav_msgs, difnav_common and difnav_policy: the navigator, assembler
    and follower import (and the navigator loads the bundled checkpoint) with every difnav_sim
    module made unimportable."""
    probe = (
        "import sys, importlib.abc\n"
        "class NoSimulator(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'difnav_sim':\n"
        "            raise ModuleNotFoundError(f'No module named {name!r} (robot install)', name=name)\n"
        "sys.meta_path.insert(0, NoSimulator())\n"
        f"for name in {ROBOT_NODES!r}:\n"
        "    __import__(name)\n"
        "from difnav_policy.checkpoint import load_checkpoint\n"
        "from difnav_policy.resources import default_checkpoint_path\n"
        "load_checkpoint(default_checkpoint_path())\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'difnav_sim'))\n")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip().splitlines()[-1] == "[]"
