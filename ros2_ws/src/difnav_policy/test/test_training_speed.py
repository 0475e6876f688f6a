"""The training-speed work computes what the previous implementation computed: the same loss and
gradients on a fixed seed, the same AdamW/EMA updates, the same bundled-checkpoint outputs."""

from dataclasses import replace

import pytest
import torch

from difnav_policy.bench_training import make_step, random_batch, reference_panoramas
from difnav_policy.checkpoint import load_checkpoint
from difnav_policy.model import DifNavPolicy
from difnav_policy.model.state_encoder import StateEncoder
from difnav_policy.resources import package_share_file
from difnav_policy.model.config import load_config
from difnav_policy.training.train import keep_freed_memory, load_optimizer_state, make_optimizer

torch.set_num_threads(1)


def bundled_policy(**overrides) -> DifNavPolicy:
    torch.manual_seed(0)
    config = replace(load_config(package_share_file("config/bundled.json")), **overrides)
    policy = DifNavPolicy(config).train()
    policy.fit_action_stats(torch.tensor([[[-0.6, -0.6]], [[0.6, 0.6]]]))
    return policy


def batch_of(policy, b=4, partial_history=False, seed=1):
    batch = random_batch(policy, b, torch.Generator().manual_seed(seed))
    if partial_history:  # a first decision (no past point) and one with a single past point
        batch["history_mask"][0] = False
        batch["history_mask"][1, 1:] = False
    return batch


def loss_and_grads(policy, batch, seed=7):
    torch.manual_seed(seed)  # dropout
    policy.zero_grad(set_to_none=True)
    loss = policy.compute_loss(batch, generator=torch.Generator().manual_seed(seed))["loss"]
    loss.backward()
    return loss.detach(), {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}


@pytest.fixture
def reference(monkeypatch):
    """Runs a callable with StateEncoder's previous panorama path."""
    def run(fn, *args):
        with monkeypatch.context() as m:
            m.setattr(StateEncoder, "_panoramas", reference_panoramas)
            return fn(*args)
    return run


@pytest.mark.parametrize("partial_history", [False, True])
def test_loss_and_gradients_match_the_previous_implementation(reference, partial_history):
    policy = bundled_policy()
    batch = batch_of(policy, partial_history=partial_history)
    ref_loss, ref_grads = reference(loss_and_grads, policy, batch)
    loss, grads = loss_and_grads(policy, batch)
    assert torch.equal(loss, ref_loss)  # same ops on the same values, same dropout masks
    assert grads.keys() == ref_grads.keys()
    for name, g in grads.items():
        torch.testing.assert_close(g, ref_grads[name], rtol=1e-5, atol=1e-8, msg=name)


def test_bundled_checkpoint_outputs_unchanged(reference):
    policy, _ = load_checkpoint(package_share_file("checkpoints/difnav_default.pt"))
    policy.eval()
    batch = batch_of(policy, b=3, partial_history=True)
    with torch.no_grad():
        ref = reference(policy.state, batch)
        now = policy.state(batch)
        act = policy.act(batch, num_samples=4, generator=torch.Generator().manual_seed(0))
        ref_act = reference(policy.act, batch, 4, torch.Generator().manual_seed(0))
    assert torch.equal(now, ref)
    assert torch.equal(act.samples, ref_act.samples) and torch.equal(act.stop_score, ref_act.stop_score)


def test_fused_adamw_and_foreach_ema_match_the_loops():
    runs = {}
    for reference_impl in (True, False):
        policy = bundled_policy()
        batch = batch_of(policy)
        torch.manual_seed(3)
        step, optimizer = make_step(policy, batch, torch.Generator().manual_seed(3), reference=reference_impl)
        first = step()
        params = [p.detach().clone() for p in policy.parameters()]
        later = [step() for _ in range(2)]
        runs[reference_impl] = (torch.stack([first, *later]), params, optimizer.param_groups[0]["fused"])
    (ref_losses, ref_params, ref_fused), (losses, params, fused) = runs[True], runs[False]
    assert not ref_fused and fused
    # One update from the same gradients: the same parameters up to float rounding. (Later steps
    # drift apart in the conv biases before GroupNorm: their gradient is float noise, ~1e-8, which
    # Adam scales to full-size steps, so any rounding difference shows there.)
    for p, q in zip(params, ref_params):
        torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(losses, ref_losses, rtol=1e-5, atol=1e-7)


def test_optimizer_state_of_an_older_run_resumes_on_the_fused_kernel():
    params = [torch.nn.Parameter(torch.randn(5, 3)), torch.nn.Parameter(torch.randn(3))]
    old = torch.optim.AdamW(params, lr=1e-3, foreach=False)
    for p in params:
        p.grad = torch.ones_like(p)
    old.step()
    new = make_optimizer(params, 1e-3, 1e-2)
    load_optimizer_state(new, old.state_dict())
    assert new.param_groups[0]["fused"] and new.param_groups[0]["weight_decay"] == old.param_groups[0]["weight_decay"]
    expected = [p.detach().clone() for p in params]
    old.step()
    after_old = [p.detach().clone() for p in params]
    with torch.no_grad():
        for p, e in zip(params, expected):
            p.copy_(e)
    new.step()
    for p, q in zip(params, after_old):
        torch.testing.assert_close(p.detach(), q)


def test_keep_freed_memory_applies_on_glibc():
    import platform

    applied = keep_freed_memory()
    if platform.libc_ver()[0] == "glibc":
        assert applied
    assert torch.ones(1000, 1000).sum() == 1e6  # the heap still works
