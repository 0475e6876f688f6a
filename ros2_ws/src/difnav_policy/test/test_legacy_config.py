"""The legacy-key shim: every config this project has stored still reads into DifNavConfig, a
config that uses a research lever is refused with a pointer to research/, and every bundled
checkpoint loads (the current one from the package, the earlier ones from git history)."""

import json
import subprocess
from pathlib import Path

import pytest
import torch

from difnav_policy.checkpoint import CheckpointError, load_checkpoint, read_checkpoint_config, save_checkpoint
from difnav_policy.legacy_config import PARAMETER_OF, RETIRED, ResearchLeverError, upgrade_config
from difnav_policy.model.config import DifNavConfig, load_config
from difnav_policy.model.policy import DifNavPolicy
from difnav_policy.resources import default_checkpoint_path

torch.set_num_threads(1)

HERE = Path(__file__).resolve().parent
# The config of every checkpoint bundled so far, by the commit that bundled it (as stored).
BUNDLED = json.loads((HERE / "bundled_configs.json").read_text())
BUNDLED_PATH = "ros2_ws/src/difnav_policy/checkpoints/difnav_default.pt"

TINY = dict(rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, depth_input_size=16, hidden_size=32,
            num_heads=2, down_dims=(16, 32), diffusion_step_embed_dim=16, distance_mlp=(16,))


def stored(config: DifNavConfig, **old_keys) -> dict:
    """config as a checkpoint of the version before the split stored it: every retired key at
    its default, and old_keys."""
    return {**config.to_dict(), **RETIRED, **old_keys}


@pytest.mark.parametrize("commit", sorted(BUNDLED), ids=lambda c: f"{c} {BUNDLED[c]['bundled']}")
def test_every_bundled_checkpoints_config_reads(commit):
    data = BUNDLED[commit]["config"]
    config = DifNavConfig.from_stored(data)
    kept = {k: v for k, v in data.items() if k in DifNavConfig.field_names()}
    assert {k: config.to_dict()[k] for k in kept} == kept  # nothing that was kept changed
    with pytest.raises(ValueError, match="unknown DifNavConfig keys"):
        DifNavConfig.from_dict(data)  # from_dict itself stays strict: only from_stored maps


def test_neutral_retired_keys_and_the_empty_extra_are_dropped():
    base = DifNavConfig(**TINY)
    assert DifNavConfig.from_stored(stored(base)) == base
    assert DifNavConfig.from_stored(stored(base, extra={})) == base
    # a parameter of a lever that is off means nothing, whatever its value
    assert DifNavConfig.from_stored(stored(base, stop_radius_m=1.5, goal_stop_m=0.5, goal_seen_m=3.0,
                                           goal_head_view_features=True)) == base
    with pytest.raises(ValueError, match="'extra' was removed"):
        DifNavConfig.from_stored(stored(base, extra={"note": 1}))
    with pytest.raises(ValueError, match=r"unknown DifNavConfig keys: \['hidden'\]"):
        DifNavConfig.from_stored({**stored(base), "hidden": 3})


@pytest.mark.parametrize("lever", [
    {"privileged_goal": True}, {"privileged_goal": True, "privileged_goal_point": "stated"},
    {"detach_history_panoramas": True}, {"stop_mode": "within_radius"},
    {"stop_mode": "within_radius", "stop_radius_m": 1.5}, {"goal_head_kind": "view_pointer"},
    {"goal_auxiliary_weight": 0.5, "stop_signal": "goal_head", "goal_stop_m": 1.5, "stop_consecutive": 2},
    {"goal_stop_fallback": True}, {"stop_consecutive": 3}])
def test_a_config_that_uses_a_research_lever_is_refused_with_a_pointer_to_research(lever, tmp_path):
    data = stored(DifNavConfig(**TINY), **lever)
    with pytest.raises(ResearchLeverError, match="research") as refused:
        DifNavConfig.from_stored(data)
    assert all(key in str(refused.value) for key in lever if key in RETIRED or key == "stop_mode")
    # a checkpoint file of it: the loaders say so, naming the file
    path = save_checkpoint(tmp_path / "research.pt", DifNavPolicy(DifNavConfig(**TINY)))
    payload = torch.load(path, weights_only=True)
    payload["config"] = data
    torch.save(payload, path)
    for read in (read_checkpoint_config, load_checkpoint):
        with pytest.raises(CheckpointError, match=r"research\.pt: incompatible config: .*research"):
            read(path)


def test_the_shim_knows_every_retired_parameters_lever():
    assert set(PARAMETER_OF) <= set(RETIRED)
    assert all(lever in RETIRED or lever in DifNavConfig.field_names() for lever, _ in PARAMETER_OF.values())
    assert not set(RETIRED) & set(DifNavConfig.field_names())  # retired means: no longer a field
    assert upgrade_config({"hidden_size": 32}, DifNavConfig) == {"hidden_size": 32}


def test_a_json_config_file_of_the_old_format_reads(tmp_path):
    path = tmp_path / "old.json"
    path.write_text(json.dumps(stored(DifNavConfig(**TINY), extra={})))
    assert load_config(path) == DifNavConfig(**TINY)


def test_the_bundled_checkpoint_loads_with_its_levers():
    policy, extra = load_checkpoint(default_checkpoint_path())
    config = policy.config
    assert (config.panorama_instruction_attention, config.episode_progress, config.stop_encoder) == (True, True, True)
    assert config.goal_auxiliary_weight == 0.5 and policy.goal_head is not None
    assert "session" not in extra.get("description", "").lower()


def _git_root() -> Path | None:
    for parent in HERE.parents:
        if (parent / ".git").exists():
            return parent
    return None


@pytest.mark.parametrize("commit", sorted(BUNDLED), ids=lambda c: f"{c} {BUNDLED[c]['bundled']}")
def test_every_earlier_bundled_checkpoint_file_loads(commit, tmp_path):
    """From git history (skipped in a clone without it): the file as bundled then, weights included."""
    root = _git_root()
    if root is None:
        pytest.skip("not a git checkout")
    out = tmp_path / "bundled.pt"
    with out.open("wb") as f:
        shown = subprocess.run(["git", "-C", str(root), "show", f"{commit}:{BUNDLED_PATH}"], stdout=f,
                               stderr=subprocess.DEVNULL)
    if shown.returncode != 0:
        pytest.skip(f"commit {commit} is not in this clone's history")
    policy, _ = load_checkpoint(out)
    data = torch.load(out, weights_only=True)
    assert data["config"] == BUNDLED[commit]["config"]
    for key, value in data["state_dict"].items():
        assert torch.equal(policy.state_dict()[key], value), key
