"""The training data of a policy: every labelled decision of the episode bags under some
directories, with the frozen features of its panoramas and instruction (data.features' cache),
as a PolicySampleDataset (`train`, held-out validation and the grounding table read it)."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import torch
from torch import nn

from .bags import list_episode_bags, read_episode_bag
from .features import EpisodeFeatures, FeatureCache, PolicySampleDataset
from .records import EpisodeRecord
from .robot_bags import RobotBagOptions, list_robot_bags, read_robot_bag
from .samples import TrainingSample, build_samples

log = logging.getLogger(__name__)


@dataclass
class TrainingData:
    bags: list[Path]
    records: list[EpisodeRecord]
    features: list[EpisodeFeatures]
    samples: list[TrainingSample]
    dataset: PolicySampleDataset


def load_training_data(policy, bag_dirs: Sequence[str | os.PathLike],
                       cache_dir: str | os.PathLike | None = None,
                       spacing: float | None = None,
                       feature_dtype: torch.dtype = torch.float32,
                       depth_cnn: nn.Module | None = None,
                       prepare_records: Callable[[object, list[EpisodeRecord]], None] | None = None,
                       robot: RobotBagOptions | None = None) -> TrainingData:
    """Read every complete episode bag under bag_dirs, build samples and their frozen features
    (from the cache when present), held in feature_dtype (TrainConfig.feature_dtype). Episodes
    without a labelled decision are left out. depth_cnn: a frozen depth CNN that encodes each
    episode's depth views as it is read (EpisodeFeatures.encode_depth). prepare_records:
    called as prepare_records(policy, records) once every record is read, to attach per-decision
    inputs (EpisodeRecord.inputs) that the bags do not hold; the package has none (the research
    tools attach inputs from the scenes). Robot bags (data.robot_bags: cameras and odometry,
    no /episode) under bag_dirs are read too, as `robot` says (RobotBagOptions: the rig, the
    decision spacing; default: the policy's waypoint_spacing, or `spacing`); RobotBagError
    when one lacks what it needs."""
    cfg = policy.config
    cache = FeatureCache(policy, cache_dir)
    bags, records, features, samples = [], [], [], []
    robot = (robot or RobotBagOptions()).resolved(
        spacing if spacing is not None else float(cfg.waypoint_spacing))
    episode_bags = list_episode_bags(bag_dirs)
    robot_bags = list_robot_bags(bag_dirs)
    for bag in episode_bags + robot_bags:
        variant = None
        if bag in robot_bags:
            variant = robot.cache_variant(bag, cfg.num_views, cfg.max_depth)
        feats = cache.load(bag, variant)
        if variant is None:
            record = read_episode_bag(bag, images=feats is None)
        else:
            record = read_robot_bag(bag, robot, images=feats is None, num_views=cfg.num_views,
                                    max_depth=cfg.max_depth)
        if not record.decisions:
            log.warning("bag %s has no decisions; skipped", bag)
            continue
        index = len(records)
        episode_samples = [replace(s, episode=index)
                           for s in build_samples([record], cfg, spacing=spacing)]
        if not episode_samples:
            log.warning("bag %s has no decision with a valid expert label; skipped", bag)
            continue
        if feats is None:
            feats = cache.compute_and_store(bag, record, variant)
        cache.check(bag, feats, record)
        if depth_cnn is not None:
            feats.encode_depth(depth_cnn)
        feats.to(feature_dtype)
        for d in record.decisions:  # the features replace the images from here on
            d.rgb = d.depth = None
        samples.extend(episode_samples)
        bags.append(bag)
        records.append(record)
        features.append(feats)
    if not samples:
        raise ValueError(f"no training samples in {list(map(str, bag_dirs))}: no complete episode "
                         "bag with a labelled decision, nor a robot bag")
    log.info("%d samples from %d bags (feature cache %s: %d hits, %d computed)", len(samples),
             len(bags), cache.cache_dir, cache.hits, cache.misses)
    if prepare_records is not None:
        prepare_records(policy, records)
    dataset = PolicySampleDataset(records, features, samples, cfg.effective_history_len)
    return TrainingData(bags, records, features, samples, dataset)
