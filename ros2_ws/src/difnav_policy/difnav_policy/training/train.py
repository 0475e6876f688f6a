"""Train the DifNav policy from episode bags (the command line, `ros2 run difnav_policy train
--bags DIR --out CKPT.pt`, is cli/train.py).

Pipeline: episode bags (mcap or sqlite3) -> records -> labelled samples -> frozen features, cached
on disk per bag -> AdamW (the fused kernel) with a cosine schedule and warmup, an EMA of the
trainable weights (diffusers EMAModel, power 0.75 as NoMaD, foreach) -> checkpoint with the EMA
weights. On CPU the heap keeps freed memory for the next step (keep_freed_memory). The checkpoint's
`extra["train_state"]` keeps the raw weights, optimizer, scheduler, EMA and step for --resume.
Runs under torchrun: with WORLD_SIZE > 1 every rank trains its DistributedSampler share and only
rank 0 writes checkpoints and logs (the logged losses are the mean over the ranks). The training
settings (length, optimizer, device, ...) are one TrainConfig (training.config), whose flags the
`dagger` and `ablations` commands share.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
from torch import nn

from ..checkpoint import load_checkpoint, save_checkpoint
from ..data.features import PackedSamples
from ..data.samples import decision_kinds
from ..data.records import EpisodeRecord
from ..data.training_data import load_training_data
from ..model.config import DifNavConfig, load_config
from ..model.policy import DifNavPolicy
from .config import TrainConfig

log = logging.getLogger(__name__)

EMA_POWER = 0.75
# glibc mallopt parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_KEEP_FREED_BYTES = 1 << 30


def keep_freed_memory() -> bool:
    """Let the C heap keep freed memory for reuse (glibc mallopt: blocks up to 1 GiB come from the
    heap, which is not trimmed below 1 GiB of free space). A CPU training step frees and
    re-allocates ~150 MB of activations; by default glibc maps such blocks fresh every time, and
    the page faults (~35k per bundled step) cost ~15 % of the step. Only memory management
    changes: the process's resident memory stays near its peak instead of shrinking between
    steps. Process-wide and permanent. Returns whether it applied (glibc only)."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _KEEP_FREED_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, _KEEP_FREED_BYTES))


def make_optimizer(params: Sequence[torch.Tensor], lr: float, weight_decay: float) -> torch.optim.AdamW:
    """train's AdamW with the fused kernel (one call for every parameter: 4-5x faster than the
    per-parameter loop on CPU, the same update up to float rounding) where torch has one for these
    parameters' device, else the foreach kernel."""
    params = list(params)
    try:
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, fused=True)
    except RuntimeError:
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, foreach=True)


def load_optimizer_state(optimizer: torch.optim.Optimizer, state: dict) -> None:
    """optimizer.load_state_dict, keeping the optimizer's kernel flags: a state saved by an older
    run carries its own (the per-parameter loop), which load_state_dict would restore."""
    flags = {k: optimizer.param_groups[0].get(k) for k in ("foreach", "fused")}
    optimizer.load_state_dict(state)
    for group in optimizer.param_groups:
        group.update(flags)
        if flags["fused"]:
            for p in group["params"]:  # the fused kernel wants its step counts on the device
                st = optimizer.state.get(p)
                if st and isinstance(st.get("step"), torch.Tensor):
                    st["step"] = st["step"].to(device=p.device, dtype=torch.float32)


# ----------------------------------------------------------------------------------------------
# Training


def trains_distance(policy: DifNavPolicy) -> bool:
    """Whether L_dist trains anything: a fixed distance head on a fixed encoder (e.g. R1's frozen
    stop_encoder) would cost a whole state-encoder pass per step for a loss that trains nothing."""
    reads = policy.stop_encoder if policy.stop_encoder is not None else policy.state_encoder
    return any(p.requires_grad for m in (policy.distance_head, reads) for p in m.parameters())


class _LossModule(nn.Module):
    """forward() = policy.compute_loss, so DistributedDataParallel sees the loss computation."""

    def __init__(self, policy: DifNavPolicy):
        super().__init__()
        self.policy = policy
        self.distance = trains_distance(policy)

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return self.policy.compute_loss(batch, distance=self.distance)


def _distributed() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        torch.distributed.init_process_group(backend)
    rank = torch.distributed.get_rank() if world > 1 else 0
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return world, rank, local


def _to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def warm_start(policy: DifNavPolicy, changes: dict, fresh: Sequence[str] = ()) -> DifNavPolicy:
    """A policy with `changes` to the config of `policy`, holding every weight of `policy`
    whose name and shape it still has (new modules start fresh, dropped ones are left out).
    For fine-tuning with an input removed or added, e.g. {"episode_progress": False}. fresh:
    top-level modules (e.g. "action_head") that start from new random weights all the same, for
    comparing heads trained on one fixed state encoder."""
    config_class = type(policy.config)
    unknown = sorted(set(changes) - set(policy.config.to_dict()))
    if unknown:
        raise ValueError(f"--set: {unknown} are no {config_class.__name__} fields")
    config = config_class.from_dict({**policy.config.to_dict(), **changes})
    changed = type(policy)(config)
    missing = [m for m in fresh if getattr(changed, m, None) is None]
    if missing:
        raise ValueError(f"--fresh: the policy has no module {missing}")
    own = changed.state_dict()
    source = {k: v for k, v in policy.state_dict().items() if k.split(".")[0] not in fresh}
    reshaped = sorted(k for k in own if k in source and own[k].shape != source[k].shape)
    if reshaped:
        raise ValueError(f"--set {changes} changes the shape of {reshaped}: a warm start keeps "
                         "the architecture's sizes")
    changed.load_state_dict({k: v for k, v in source.items() if k in own}, strict=False)
    if changed.stop_encoder is not None and policy.stop_encoder is None and "stop_encoder" not in fresh:
        # A new stop encoder starts as the state encoder it branches from, not from random weights.
        changed.stop_encoder.load_state_dict(policy.state_encoder.state_dict())
        log.info("stop encoder initialised from the state encoder")
    log.info(f"warm start with {changes}: {len([k for k in own if k in source])} tensors kept, "
             f"new: {sorted(k for k in own if k not in source) or 'none'}, "
             f"dropped: {sorted(k for k in source if k not in own) or 'none'}")
    return changed


def frozen_depth_cnn(policy: DifNavPolicy, trained: bool, packed: bool) -> nn.Module:
    """TrainConfig.freeze_depth_cnn: fix the state encoder's depth CNN (and the stop encoder's,
    which must equal it, since one encoding of the views serves both) and return it, to encode
    the cached depth views once (load_training_data). trained: the policy comes from init or
    resume; packed: the batches come from PackedSamples (one process, no loader workers)."""
    depth_cnn = policy.state_encoder.depth_cnn
    if depth_cnn is None:
        raise ValueError("freeze_depth_cnn needs the depth encoder 'cnn' (a ResNet-50 is frozen anyway)")
    if not trained:
        raise ValueError("freeze_depth_cnn needs init or resume: a trained depth CNN to keep")
    if not packed:
        raise ValueError("freeze_depth_cnn needs the packed batches (one process, num_workers 0)")
    depth_cnn.requires_grad_(False)
    if policy.stop_encoder is not None:
        stop_cnn = policy.stop_encoder.depth_cnn
        if any(not torch.equal(a, b) for a, b in zip(depth_cnn.state_dict().values(),
                                                     stop_cnn.state_dict().values())):
            raise ValueError("freeze_depth_cnn: the stop encoder's depth CNN differs from the "
                             "state encoder's, so one encoding cannot serve both")
        stop_cnn.requires_grad_(False)
    return depth_cnn


def freeze_all_but(policy: DifNavPolicy, modules: Sequence[str] | None, trained: bool) -> list[nn.Module]:
    """TrainConfig.train_only: keep every top-level module but `modules` fixed; returns the
    frozen ones (to be kept in eval mode while training). trained: the policy comes from init or
    resume (fixing random weights would be useless)."""
    if not modules:
        return []
    if not trained:
        raise ValueError("train_only needs init or resume: trained weights to keep fixed")
    missing = [m for m in modules if getattr(policy, m, None) is None]
    if missing:
        raise ValueError(f"train_only: the policy has no {missing} (goal_head exists only with "
                         "goal_auxiliary_weight > 0)")
    frozen = []
    for name, module in policy.named_children():
        if name not in modules:
            module.requires_grad_(False)
            frozen.append(module)
    log.info("training only %s; fixed: %s", list(modules), [n for n, _ in policy.named_children()
                                                          if n not in modules])
    return frozen


def parse_config_changes(items: Sequence[str]) -> dict:
    """["episode_progress=false", "stop_threshold=0.1"] -> {"episode_progress": False, ...}
    (values are JSON, else strings)."""
    changes = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set takes FIELD=VALUE, got {item!r}")
        try:
            changes[key] = json.loads(value)
        except json.JSONDecodeError:
            changes[key] = value
    return changes


def train(config: str | os.PathLike | DifNavConfig | None, bag_dirs: Sequence[str | os.PathLike],
          out: str | os.PathLike, train_config: TrainConfig | None = None, *,
          init: str | os.PathLike | None = None, init_changes: dict | None = None,
          init_fresh: Sequence[str] = (), resume: bool = False,
          val_bags: Sequence[str | os.PathLike] | None = None,
          log_path: str | os.PathLike | None = None, policy_class: type = DifNavPolicy,
          prepare_records: Callable[[DifNavPolicy, list[EpisodeRecord]], None] | None = None,
          robot_bags=None, **overrides) -> Path:
    """Train and write the EMA checkpoint to `out`; returns `out`.

    config: preset/JSON/config for a fresh policy (ignored with init or resume: the checkpoint's
    config is used). init: fine-tune from this checkpoint, keeping its action stats;
    init_changes: config changes for it (warm_start; ignored when resuming); init_fresh: its
    top-level modules that start from random weights (warm_start's fresh). resume:
    continue from `out` (weights, optimizer, scheduler, EMA, step) to the requested total
    epochs/steps. val_bags: held-out bags measured every val_every steps with the EMA weights
    (loss, waypoint angle, distance error; see training.validation); the curves go to
    `<out stem>.curves.png`. log_path: the JSON training log (default `<out stem>.log.json`).
    train_config: how to train (TrainConfig: exactly one of epochs or steps, batch size, lr,
    device, ...; default TrainConfig()); keyword `overrides` are TrainConfig fields that replace
    its values, e.g. train(cfg, bags, out, steps=100, lr=1e-3). Raises ValueError for invalid
    settings (TrainConfig.validate), TypeError for a keyword that is no TrainConfig field.
    policy_class: the policy (and through its config_class the config) to build and load
    (DifNavPolicy; the research tools pass their subclass); prepare_records: attaches inputs the
    bags do not hold to the records (data.training_data.load_training_data). robot_bags:
    data.robot_bags.RobotBagOptions for the robot bags (cameras + odometry, no /episode) under
    bag_dirs and val_bags (the rig, the decision spacing).
    """
    from diffusers.optimization import get_cosine_schedule_with_warmup
    from diffusers.training_utils import EMAModel
    from tqdm import tqdm

    settings = (train_config if train_config is not None else TrainConfig()).replace(**overrides)
    settings.validate()
    epochs, steps, batch_size = settings.epochs, settings.steps, settings.batch_size
    seed, cache_dir, spacing = settings.seed, settings.cache_dir, settings.spacing
    num_workers, device = settings.num_workers, settings.device
    out = Path(out)
    log_path = Path(log_path) if log_path else out.with_name(out.stem + ".log.json")
    world, rank, local_rank = _distributed()
    if device is None:
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and world > 1:
        device = f"cuda:{local_rank}"
    dev = torch.device(device)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    if settings.num_threads is not None:
        torch.set_num_threads(int(settings.num_threads))
    torch.manual_seed(seed + rank)
    np.random.seed(seed + rank)

    resume_state = None
    if resume and out.exists():
        policy, extra = load_checkpoint(out, policy_class=policy_class)
        resume_state = (extra or {}).get("train_state")
        if resume_state is None:
            raise ValueError(f"--resume: {out} holds no train_state (not written by train)")
        policy.load_state_dict(resume_state["model"])
    elif init is not None:
        policy, _ = load_checkpoint(init, policy_class=policy_class)
        if init_changes or init_fresh:
            policy = warm_start(policy, init_changes or {}, init_fresh)
    else:
        policy = policy_class(load_config(config if config is not None else "cpu", policy_class.config_class))
    if settings.distance_loss_weight is not None:
        # A loss weight, not architecture: fine-tuning may change it (and the checkpoint records it).
        policy.config = replace(policy.config,
                                distance_loss_weight=float(settings.distance_loss_weight))
    policy.to(dev)

    depth_cnn = None
    if settings.freeze_depth_cnn:
        depth_cnn = frozen_depth_cnn(policy, trained=init is not None or resume_state is not None,
                                     packed=world == 1 and num_workers == 0)
    # Rank 0 fills the feature cache first; the others then read it instead of re-encoding.
    if world > 1 and rank != 0:
        torch.distributed.barrier()
    data = load_training_data(policy, bag_dirs, cache_dir, spacing,
                              feature_dtype=getattr(torch, settings.feature_dtype), depth_cnn=depth_cnn,
                              prepare_records=prepare_records, robot=robot_bags)
    if world > 1 and rank == 0:
        torch.distributed.barrier()

    if resume_state is None and init is None:
        actions = torch.from_numpy(np.stack([s.action for s in data.samples]))
        policy.fit_action_stats(actions)

    dataset = data.dataset
    if world > 1:
        sampler = torch.utils.data.DistributedSampler(dataset, world, rank, shuffle=True, seed=seed)
    else:
        sampler = torch.utils.data.RandomSampler(
            dataset, generator=torch.Generator().manual_seed(seed))
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, sampler=sampler,
                                         collate_fn=dataset.collate, num_workers=num_workers,
                                         drop_last=len(dataset) >= batch_size * world,
                                         pin_memory=dev.type == "cuda")
    # One process on one device: batches are gathered from packed feature tables (same batches
    # as the loader's collate, many times faster); DDP and loader workers keep the DataLoader.
    packed = PackedSamples(dataset) if world == 1 and num_workers == 0 else None
    order = torch.Generator().manual_seed(seed)
    hard_weights = None
    if settings.hard_decision_weight != 1.0:
        if packed is None:
            raise ValueError("hard_decision_weight needs the packed batches (one process, num_workers 0)")
        hard = torch.from_numpy(decision_kinds(packed.rest) != "straight")
        hard_weights = torch.where(hard, float(settings.hard_decision_weight), 1.0).double()
        log.info("hard decisions (first, turns): %d of %d samples, drawn x%g", int(hard.sum()),
                 len(hard), settings.hard_decision_weight)

    def epoch_batches():
        if packed is None:
            yield from loader
            return
        if hard_weights is None:
            perm = torch.randperm(len(packed), generator=order)
        else:
            perm = torch.multinomial(hard_weights, len(packed), replacement=True, generator=order)
        usable = len(perm) - len(perm) % batch_size if len(perm) >= batch_size else len(perm)
        for start in range(0, usable, batch_size):
            yield packed.batch(perm[start:start + batch_size])

    validation = None
    if val_bags and rank == 0:
        from .validation import HeldOutValidation

        held_out = load_training_data(policy, val_bags, cache_dir, spacing, prepare_records=prepare_records,
                                      robot=robot_bags)
        validation = HeldOutValidation(PackedSamples(held_out.dataset), seed=seed)
        log.info("held-out validation on %d samples from %d bags", len(held_out.samples), len(held_out.bags))

    steps_per_epoch = max(1, len(loader))
    total_steps = steps if steps is not None else epochs * steps_per_epoch
    warmup_steps = settings.warmup_steps
    if warmup_steps is None:
        warmup_steps = min(500, total_steps // 10)

    if depth_cnn is not None:
        log.info("depth CNN frozen: %d depth views encoded once, as they were read",
                 int(packed.tables["depth"].shape[0]))
    frozen_modules = freeze_all_but(policy, settings.train_only, init is not None or resume_state is not None)
    trainable = [p for p in policy.parameters() if p.requires_grad]
    optimizer = make_optimizer(trainable, settings.lr, settings.weight_decay)
    scheduler = get_cosine_schedule_with_warmup(optimizer, warmup_steps, total_steps)
    ema = EMAModel(trainable, power=EMA_POWER, use_ema_warmup=True, foreach=True)
    step = 0
    history: list[dict] = []
    if resume_state is not None:
        load_optimizer_state(optimizer, resume_state["optimizer"])
        scheduler.load_state_dict(resume_state["scheduler"])
        ema.load_state_dict(resume_state["ema"])
        step = int(resume_state["step"])
        history = list(resume_state.get("history", []))
        if resume_state.get("total_steps") != total_steps:
            # A longer run than first planned: the cosine schedule stretches to the new total.
            scheduler = get_cosine_schedule_with_warmup(optimizer, warmup_steps, total_steps,
                                                        last_epoch=step - 1)
    ema.to(dev)

    model: nn.Module = _LossModule(policy)
    if world > 1:
        model = nn.parallel.DistributedDataParallel(
            model, device_ids=[dev.index] if dev.type == "cuda" else None,
            find_unused_parameters=False)

    val_seconds = [0.0]

    def validate() -> None:
        if validation is None:
            return
        began = time.perf_counter()
        ema.store(trainable)
        ema.copy_to(trainable)
        try:
            entry = {"step": step, **validation.measure(policy)}
        finally:
            ema.restore(trainable)
            for module in frozen_modules:  # measure() restores training mode on every module
                module.eval()
        history.append(entry)
        val_seconds[0] += time.perf_counter() - began
        bar.write(f"step {step}: " + ", ".join(f"{k} {v:.4g}" for k, v in entry.items() if k != "step"))

    def checkpoint() -> None:
        if rank != 0:
            return
        train_state = {
            "model": {k: v.detach().cpu() for k, v in policy.state_dict().items()},
            "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
            "ema": ema.state_dict(), "step": step, "total_steps": total_steps,
            "history": history,
        }
        extra = {"train_state": train_state, "step": step,
                 "bags": [str(b) for b in data.bags], "num_samples": len(dataset)}
        ema.store(trainable)
        ema.copy_to(trainable)
        try:
            save_checkpoint(out, policy, extra)  # atomic: written to a .tmp, then renamed
        finally:
            ema.restore(trainable)

    start_step = step
    if dev.type == "cpu":
        keep_freed_memory()  # after the data is loaded: only the steps' activations stay cached
    policy.train()
    for module in frozen_modules:
        module.eval()
    bar = tqdm(total=total_steps, initial=step, disable=not settings.progress or rank != 0,
               desc="train", dynamic_ncols=True)
    t0 = time.perf_counter()
    seen = 0
    epoch = step // steps_per_epoch
    while step < total_steps:
        if world > 1:
            sampler.set_epoch(epoch)
        for batch in epoch_batches():
            if step >= total_steps:
                break
            losses = model(_to_device(batch, dev))
            optimizer.zero_grad(set_to_none=True)
            losses["loss"].backward()
            optimizer.step()
            scheduler.step()
            ema.step(trainable)
            step += 1
            seen += batch["action"].shape[0] * world
            if step % settings.log_every == 0 or step == total_steps or step == start_step + 1:
                entry = {"step": step, "epoch": epoch, "lr": scheduler.get_last_lr()[0]}
                values = torch.stack([v.detach().float() for v in losses.values()])
                if world > 1:  # the global batch's losses (the mean over the ranks), not rank 0's share's
                    torch.distributed.all_reduce(values)
                    values /= world
                entry.update(zip(losses, values.tolist()))
                history.append(entry)
                bar.set_postfix(loss=f"{entry['loss']:.4f}")
            bar.update(1)
            if settings.val_every and step % settings.val_every == 0 and step < total_steps:
                validate()
            every = settings.checkpoint_every
            if every and step % every == 0 and step < total_steps:
                checkpoint()
        epoch += 1
    elapsed = time.perf_counter() - t0 - val_seconds[0]
    throughput = seen / elapsed if elapsed > 0 and seen else 0.0
    validate()
    bar.close()
    checkpoint()
    if rank == 0:
        summary = {
            "out": str(out), "config": policy.config.to_dict(), "bags": [str(b) for b in data.bags],
            "num_samples": len(dataset), "batch_size": batch_size, "world_size": world,
            "device": str(dev), "steps": step, "steps_this_run": step - start_step,
            "samples_per_s": throughput, "seconds": elapsed, "train_config": settings.to_dict(),
            "losses": history,
        }
        tmp = log_path.with_name(log_path.name + ".tmp")
        tmp.write_text(json.dumps(summary, indent=1))
        os.replace(tmp, log_path)
        from .validation import plot_learning_curves

        plot_learning_curves(history, out.with_name(out.stem + ".curves.png"),
                             f"{out.name}: {len(dataset)} samples, batch {batch_size}")
        print(f"trained {step - start_step} steps ({step} total) on {len(dataset)} samples: "
              f"{throughput:.1f} samples/s on {dev}; checkpoint {out}, log {log_path}", flush=True)
    if world > 1:
        torch.distributed.barrier()
    return out
