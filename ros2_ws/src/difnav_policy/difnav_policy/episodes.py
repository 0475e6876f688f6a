"""Which episodes of a dataset split a run takes: the split file, route-balanced order, subsets.

Shared by evaluation (graph and in-process), DAgger collection and the studies; no ROS.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path


def dataset_split_file(dataset: Path, split: str) -> Path:
    if dataset.is_file():
        return dataset
    path = dataset / "episodes" / split / f"{split}.json.gz"
    if not path.exists():
        raise FileNotFoundError(f"no split '{split}' in dataset {dataset} (looked for {path})")
    return path


def route_balanced(episodes) -> list:
    """Episodes reordered so that every route (trajectory) comes once before any comes twice,
    categories interleaved: the first N then cover as many routes as N can."""
    by_category: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for episode in episodes:
        route = str(episode.trajectory_id) if episode.trajectory_id not in (None, "") else str(episode.episode_id)
        by_category[episode.scene_category or "user"][route].append(episode)
    per_category = []
    for routes in by_category.values():
        rounds = max(len(members) for members in routes.values())
        per_category.append([members[k] for k in range(rounds) for members in routes.values()
                             if k < len(members)])
    longest = max((len(c) for c in per_category), default=0)
    return [c[i] for i in range(longest) for c in per_category if i < len(c)]


def select_episodes(dataset: Path, split: str, per_category: int | None, limit: int | None,
                    episode_ids=None):
    """The episodes to run: the given ids in order, else the whole split; --per-category N and
    --episodes N pick route-balanced subsets (one instruction per route before a second one)."""
    from difnav_sim.tasks.episode import load_r2r

    r2r = load_r2r(dataset_split_file(dataset, split))
    episodes = route_balanced(list(r2r))
    if episode_ids:
        wanted = [str(e) for e in episode_ids]
        missing = [e for e in wanted if e not in r2r]
        if missing:
            raise KeyError(f"episodes not in split '{split}': {missing}")
        episodes = [r2r.get(e) for e in wanted]
    elif per_category:
        by_category = defaultdict(list)
        for episode in episodes:
            by_category[episode.scene_category or "user"].append(episode)
        episodes = route_balanced([e for members in by_category.values() for e in members[:per_category]])
    if limit:
        episodes = episodes[:limit]
    return r2r, episodes
