"""The legacy-key shim: stored configs of older versions (checkpoints, results files, JSON config
files) read into today's config classes.

Every checkpoint this project has written is format "difnav-checkpoint" version 1; what changed
between versions is the config's keys. The rule, applied to each stored key the reading class
(DifNavConfig, or research's subclass) does not have:

1. "extra", a field that was never read and was removed, is dropped when empty ({}, the only
   value ever written); any other value is an error.
2. A retired key (RETIRED: the experiment levers and diagnosis controls that moved to research/)
   is dropped silently when it holds its neutral value (the value under which the lever does
   nothing, its old default) or when the lever it parametrises is off (PARAMETER_OF).
3. A retired key with any other value, or a kept key holding a value that only research offers
   (RESEARCH_VALUES, e.g. stop_mode "within_radius"), means the stored policy uses a research
   lever: ResearchLeverError, which names the keys and points to research/.
4. Any other unknown key is left for the class's from_dict, which refuses it.
"""

from __future__ import annotations

from typing import Any, Mapping

REMOVED_EMPTY = "extra"
# Retired key -> its neutral value (each was a DifNavConfig field with this default).
RETIRED: dict[str, Any] = {
    "detach_history_panoramas": False,
    "stop_radius_m": 2.0,
    "goal_head_kind": "mlp",
    "goal_head_view_features": False,
    "stop_signal": "distance_head",
    "goal_stop_m": 2.0,
    "stop_consecutive": 1,
    "goal_stop_fallback": False,
    "goal_seen_m": 9.0,
    "privileged_goal": False,
    "privileged_goal_point": "goal",
}
# Retired parameter -> (the key of the lever it parametrises, that lever's neutral value): the
# parameter means nothing, whatever its value, while its lever is neutral.
PARAMETER_OF: dict[str, tuple[str, Any]] = {
    "stop_radius_m": ("stop_mode", "distance"),  # only stop_mode "within_radius" reads it
    "goal_stop_m": ("stop_signal", "distance_head"),
    "goal_seen_m": ("goal_stop_fallback", False),
    "goal_head_view_features": ("goal_head_kind", "mlp"),
}
# Kept key -> values of it that only the research tools implement.
RESEARCH_VALUES: dict[str, tuple[Any, ...]] = {"stop_mode": ("within_radius",)}
RESEARCH_HINT = ("load it with the research tools (research/README.md: "
                 "research.extension.load_research_checkpoint)")


class ResearchLeverError(ValueError):
    """A stored config uses an experiment lever or a diagnosis control that lives in research/."""


def _neutral(data: Mapping[str, Any], key: str) -> bool:
    if data[key] == RETIRED[key]:
        return True
    lever = PARAMETER_OF.get(key)
    if lever is None:
        return False
    lever_key, lever_neutral = lever
    value = data.get(lever_key, RETIRED.get(lever_key, lever_neutral))
    if lever_key in RESEARCH_VALUES:  # a kept key: neutral unless it holds a research value
        return value not in RESEARCH_VALUES[lever_key]
    return value == lever_neutral


def upgrade_config(data: Mapping[str, Any], config_class) -> dict[str, Any]:
    """The stored config dict `data` with its legacy keys mapped for config_class (a DifNavConfig
    class: its field_names() and choices()); see the module docstring for the rule."""
    data = dict(data)
    fields = set(config_class.field_names())
    if REMOVED_EMPTY in data and REMOVED_EMPTY not in fields:
        legacy = data.pop(REMOVED_EMPTY)
        if legacy != {}:
            raise ValueError(f"config key {REMOVED_EMPTY!r} was removed (it was never read); only an empty "
                             f"one is accepted from old files, got {legacy!r}")
    in_use = []
    for key, values in RESEARCH_VALUES.items():
        if data.get(key) in values and data[key] not in config_class.choices().get(key, ()):
            in_use.append(f"{key}={data[key]!r}")
    retired = [key for key in data if key in RETIRED and key not in fields]
    in_use += [f"{key}={data[key]!r}" for key in retired if not _neutral(data, key)]
    if in_use:
        raise ResearchLeverError(f"this config uses research levers that {config_class.__name__} does not "
                                 f"have ({', '.join(in_use)}): {RESEARCH_HINT}")
    return {key: value for key, value in data.items() if key not in retired}
