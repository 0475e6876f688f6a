"""The fast inference paths against their references, on fixed seeds: the DDPM / DDIM step plans
against diffusers' schedulers (bit-identical), the dense U-Net copy against ConditionalUnet1D, the
fast sampler against the reference loop, the fused EfficientNet against the traced graph
(bit-identical), and whole decisions of the bundled checkpoint with and without the fast paths."""

import math

import numpy as np
import pytest
import torch

from difnav_policy.agent import NavigatorAgent
from difnav_policy.model import DifNavConfig, DifNavPolicy
from difnav_policy.model.diffusion_head import DiffusionHead, make_scheduler
from difnav_policy.model.encoders import EfficientNetLite0Encoder
from difnav_policy.model.fast_unet import DenseConditionalUnet1D
from difnav_policy.model.sampler import make_step_plan
from difnav_policy.model.unet import ConditionalUnet1D

torch.set_num_threads(1)


def _perturbed(module, seed=0, scale=0.1):
    """Random weights off their initialisation (GroupNorm affines, biases) so that every term matters."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(torch.randn(p.shape, generator=g) * scale)
    return module.eval()


@pytest.mark.parametrize("kind", ["ddpm", "ddim"])
@pytest.mark.parametrize("train_steps,inference_steps", [(10, 10), (100, 10), (10, 4)])
def test_step_plan_is_bit_identical_to_diffusers(kind, train_steps, inference_steps):
    scheduler = make_scheduler(kind, train_steps)
    scheduler.set_timesteps(inference_steps)
    plan = make_step_plan(make_scheduler(kind, train_steps), inference_steps)
    assert torch.equal(plan.timesteps, scheduler.timesteps)
    x = torch.randn(16, 1, 2, generator=torch.Generator().manual_seed(0)) * 1.5
    ours, theirs = x.clone(), x.clone()
    g_ours, g_theirs = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    for k, t in enumerate(scheduler.timesteps):
        eps = torch.randn(x.shape, generator=torch.Generator().manual_seed(100 + k)) * 2  # drives clipping too
        theirs = scheduler.step(eps, t, theirs, generator=g_theirs).prev_sample
        ours = plan.step(k, eps, ours, g_ours)
        assert torch.equal(ours, theirs), (kind, k, (ours - theirs).abs().max())
    assert torch.equal(g_ours.get_state(), g_theirs.get_state())  # the same noise draws


@pytest.mark.parametrize("horizon,dims,dsed,cond_dim", [(1, (64, 128, 256), 64, 128), (1, (32, 64), 16, 24),
                                                        (3, (16, 32, 64), 32, 16), (8, (16, 32), 16, 8),
                                                        (2, (16, 16, 32), 16, 8)])  # identity residuals
def test_dense_unet_matches_the_module(horizon, dims, dsed, cond_dim):
    torch.manual_seed(0)
    unet = _perturbed(ConditionalUnet1D(2, cond_dim, dims, dsed))
    dense = DenseConditionalUnet1D(unet, horizon)
    b, n = 2, 3
    cond = torch.randn(b, cond_dim)
    timesteps = torch.tensor([9, 4, 0])
    film = dense.condition(cond, timesteps, n)
    x = torch.randn(b * n, horizon, 2)
    with torch.no_grad():
        for k, t in enumerate(timesteps):
            ref = unet(x, t.expand(b * n), cond.repeat_interleave(n, dim=0))
            torch.testing.assert_close(dense(x, k, film), ref, atol=2e-5, rtol=1e-5)


@pytest.mark.parametrize("kind", ["ddpm", "ddim"])
def test_fast_sampler_matches_the_reference_loop(kind):
    torch.manual_seed(1)
    head = _perturbed(DiffusionHead(32, down_dims=(32, 64, 128), diffusion_step_embed_dim=32, scheduler=kind))
    cond = torch.randn(2, 32)
    g_ref, g_fast = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    ref = head.sample(cond, 8, g_ref, reference=True)
    head.set_fast_network(head.build_fast_network())
    fast = head.sample(cond, 8, g_fast)
    assert fast.shape == ref.shape == (2, 8, 1, 2)
    torch.testing.assert_close(fast, ref, atol=1e-4, rtol=0)
    assert torch.equal(g_fast.get_state(), g_ref.get_state())
    # reference=True ignores the fast copy; training mode never uses it.
    assert torch.equal(head.sample(cond, 8, torch.Generator().manual_seed(5), reference=True), ref)
    head.train()
    assert torch.equal(head.sample(cond, 8, torch.Generator().manual_seed(5)), ref)


def test_fast_copy_follows_changed_weights():
    torch.manual_seed(2)
    head = DiffusionHead(16, down_dims=(16, 32), diffusion_step_embed_dim=16).eval()
    head.set_fast_network(head.build_fast_network())
    cond = torch.randn(1, 16)
    before = head.sample(cond, 4, torch.Generator().manual_seed(0))
    other = _perturbed(DiffusionHead(16, down_dims=(16, 32), diffusion_step_embed_dim=16), seed=3)
    head.load_state_dict(other.state_dict())  # in place: the copy is stale and rebuilt
    after = head.sample(cond, 4, torch.Generator().manual_seed(0))
    ref = head.sample(cond, 4, torch.Generator().manual_seed(0), reference=True)
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, ref, atol=1e-4, rtol=0)


def test_policy_train_drops_the_fast_copy():
    config = DifNavConfig(num_views=2, rgb_hw=(16, 16), depth_hw=(16, 16), rgb_input_size=32, hidden_size=32,
                          num_heads=4, panorama_layers=1, cross_modal_layers=1, instruction_layers=0,
                          down_dims=(16, 32), diffusion_step_embed_dim=16, depth_input_size=16,
                          depth_cnn_channels=(8, 16))
    policy = DifNavPolicy(config)
    policy.optimize_for_inference()
    assert isinstance(policy.action_head._fast_net, DenseConditionalUnet1D)
    policy.train()
    assert policy.action_head._fast_net is None


# The cases cover PyTorch's choice of convolution backend that the fused path mirrors: with one
# thread and a batch under 16 the 1x1 convolutions leave oneDNN, a single small image also the stem.
@pytest.mark.parametrize("size,views,threads", [(64, 12, 2), (64, 12, 1), (64, 16, 1), (64, 1, 2), (64, 1, 1),
                                                (128, 3, 1)])
def test_fused_efficientnet_is_bit_identical_to_the_traced_graph(size, views, threads):
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        enc = EfficientNetLite0Encoder(size)
        rgb = torch.from_numpy(np.random.default_rng(size + views).integers(0, 256, (views, size, size, 3),
                                                                            dtype=np.uint8))
        with torch.inference_mode():
            enc.enable_jit(True, reference=True)
            traced = enc(rgb)
            enc.enable_jit(True)
            fused = enc(rgb)
            fused_again = enc(rgb)  # with the weights packed for this shape
        assert torch.equal(fused, traced)
        assert torch.equal(fused_again, traced)
    finally:
        torch.set_num_threads(previous)


def test_bundled_checkpoint_decides_the_same_on_the_fast_path():
    """Five decisions of the trained bundled policy, fast path against the eager reference, with the
    same seed: the same waypoints up to float rounding and the same stop decisions."""
    from difnav_policy.checkpoint import load_checkpoint
    from difnav_policy.resources import default_checkpoint_path

    path = default_checkpoint_path()
    if not path.is_file():
        pytest.skip(f"no bundled checkpoint at {path}")
    runs = {}
    for optimize in (False, True):
        policy, _ = load_checkpoint(path)
        agent = NavigatorAgent(policy, num_samples=8, seed=3, optimize=optimize)
        cfg = policy.config
        agent.reset("Walk down the hallway and stop at the second door on the left.")
        rng = np.random.default_rng(0)
        decisions = []
        for step in range(5):
            rgb = rng.integers(0, 256, (cfg.num_views, *cfg.rgb_hw, 3), dtype=np.uint8)
            depth = rng.uniform(0.3, 8.0, (cfg.num_views, *cfg.depth_hw)).astype(np.float32)
            headings = np.arange(cfg.num_views) * 2 * math.pi / cfg.num_views
            decisions.append(agent.decide(rgb, depth, headings, (0.4 * step, 0.1 * step, 0.0, 0.2 * step)))
        runs[optimize] = decisions
        if optimize:
            assert isinstance(policy.action_head._fast_net, DenseConditionalUnet1D)
    for ref, fast in zip(runs[False], runs[True]):
        np.testing.assert_allclose(fast.samples_world, ref.samples_world, atol=1e-4)
        np.testing.assert_allclose(fast.waypoint_world, ref.waypoint_world, atol=1e-4)
        assert fast.stop == ref.stop
        assert fast.predicted_distance == pytest.approx(ref.predicted_distance, abs=1e-5)


def test_bench_latency_reports_both_paths(tmp_path):
    import json

    from difnav_policy.bench_latency import bench_config

    config = DifNavConfig(num_views=2, rgb_hw=(32, 32), depth_hw=(16, 16), rgb_input_size=32, hidden_size=32,
                          num_heads=4, panorama_layers=1, cross_modal_layers=1, instruction_layers=0,
                          down_dims=(16, 32), diffusion_step_embed_dim=16, depth_input_size=16,
                          depth_cnn_channels=(8, 16))
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(config.to_dict()))
    r = bench_config(str(path), repeats=2, num_samples=4, jit=True, reference=True, clock="cpu")
    assert set(r["modes"]) == {"fast", "reference"}
    for mode in r["modes"].values():
        assert mode["decision"]["median"] > 0 and set(mode["parts_ms"]) >= {"frozen_encoders", "sampling"}
    assert r["waypoint_diff_m"] < 1e-4
    # The stop's FLOPs count the stop encoder's own pass where the config has one.
    assert 0 < r["flops"]["stop"] < r["flops"]["state_encoder"]
    path.write_text(json.dumps({**config.to_dict(), "stop_encoder": True}))
    branched = bench_config(str(path), repeats=1, num_samples=4, jit=False, reference=False, clock="cpu")
    assert branched["flops"]["stop"] == r["flops"]["stop"] + r["flops"]["state_encoder"]
