"""Imports run one way: experiments -> dagger / evaluation -> graph -> core.

Every module's imports (lazy ones inside functions included, relative ones resolved) are read
with ast; nothing is imported. Layers of difnav_policy:
- experiments/: the studies (the DAgger protocol, the ablations); may import anything.
- evaluation/ and dagger/: side by side; dagger never imports evaluation, so evaluation's use of
  the DAgger mixing rule (in_process) runs one way and the two never form a cycle.
- graph/: the process harness; imports neither evaluation, dagger, experiments nor the nodes.
- core: everything else (model, data, training, baselines, history, agent, checkpoint, ...); the
  node adapters may use the ROS-free DAgger cores (dagger.expert, dagger.mixing) and nothing else
  of the layers above.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = "difnav_policy"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
UPPER = ("graph", "evaluation", "dagger", "experiments")
# Subpackage -> the difnav_policy subpackages its modules must not import.
FORBIDDEN = {
    "graph": {"evaluation", "dagger", "experiments", "nodes"},
    "evaluation": {"experiments"},
    "dagger": {"evaluation", "experiments"},
    "experiments": set(),
}
# What a core module may import of the layers above it.
CORE_ALLOWED = {"nodes": {"dagger.expert", "dagger.mixing"}}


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
    return bad


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_one_way(path):
    assert violations(path) == [], f"{module_name(path)} imports against the layering"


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


def test_the_process_harness_takes_the_qos_profiles_from_their_home():
    runner = imported_modules(ROOT / "graph" / "runner.py")
    assert "difnav_sim.nodes.qos" in runner and "difnav_policy.nodes.qos" not in runner
