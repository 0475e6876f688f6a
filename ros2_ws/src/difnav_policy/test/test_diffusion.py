"""Diffusion head: a bimodal target stays bimodal, while regression averages the modes."""

import pytest
import torch

from difnav_policy.model.diffusion_head import DiffusionHead, select_sample
from difnav_policy.model.regression_head import RegressionHead

# One intra-op thread: on a shared 2-core machine, two OpenMP threads stall on each other.
torch.set_num_threads(1)

COND_DIM = 8


def bimodal_batch(g, b=128):
    """Normalised actions (0.5, +0.5) or (0.5, -0.5) with equal probability, same condition."""
    y = torch.where(torch.rand(b, generator=g) < 0.5, 0.5, -0.5)
    action = torch.stack([torch.full((b,), 0.5), y], -1)[:, None]
    return torch.ones(b, COND_DIM), action


def train(head, steps, lr, seed=0):
    torch.manual_seed(seed)
    g = torch.Generator().manual_seed(seed)
    opt = torch.optim.AdamW(head.parameters(), lr=lr)
    for _ in range(steps):
        cond, action = bimodal_batch(g)
        loss = head.loss(cond, action, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return head.eval()


@pytest.fixture(scope="module")
def trained_diffusion():
    torch.manual_seed(0)
    head = DiffusionHead(COND_DIM, horizon=1, down_dims=(16, 32), diffusion_step_embed_dim=16)
    return train(head, steps=300, lr=3e-3)


def test_diffusion_covers_both_modes(trained_diffusion):
    samples = trained_diffusion.sample(torch.ones(1, COND_DIM), 200, generator=torch.Generator().manual_seed(1))
    assert samples.shape == (1, 200, 1, 2)
    y = samples[0, :, 0, 1]
    x = samples[0, :, 0, 0]
    upper = float(((y - 0.5).abs() < 0.2).float().mean())
    lower = float(((y + 0.5).abs() < 0.2).float().mean())
    near_mean = float((y.abs() < 0.15).float().mean())
    assert upper >= 0.2 and lower >= 0.2, (upper, lower)
    assert upper + lower >= 0.8
    assert near_mean < 0.1
    assert float((x - 0.5).abs().median()) < 0.15


def test_regression_collapses_to_the_mean():
    torch.manual_seed(0)
    head = train(RegressionHead(COND_DIM, horizon=1, hidden=64), steps=200, lr=3e-3)
    out = head.sample(torch.ones(1, COND_DIM), 8)
    assert out.shape == (1, 8, 1, 2)
    assert abs(float(out[0, 0, 0, 1])) < 0.15
    assert abs(float(out[0, 0, 0, 0]) - 0.5) < 0.15


def test_sampling_is_seeded_and_ddim_works(trained_diffusion):
    cond = torch.randn(2, COND_DIM)
    a = trained_diffusion.sample(cond, 5, generator=torch.Generator().manual_seed(9))
    b = trained_diffusion.sample(cond, 5, generator=torch.Generator().manual_seed(9))
    assert torch.equal(a, b)
    ddim = DiffusionHead(COND_DIM, down_dims=(16, 32), diffusion_step_embed_dim=16, scheduler="ddim",
                         num_inference_steps=4)
    ddim.noise_pred_net.load_state_dict(trained_diffusion.noise_pred_net.state_dict())
    out = ddim.eval().sample(torch.ones(1, COND_DIM), 100, generator=torch.Generator().manual_seed(2))
    assert len(ddim.sampler.timesteps) == 4
    assert out.shape == (1, 100, 1, 2) and bool((out.abs() <= 1).all())
    y = out[0, :, 0, 1]
    assert float((y > 0.25).float().mean()) >= 0.2 and float((y < -0.25).float().mean()) >= 0.2


def test_loss_rejects_wrong_action_shape(trained_diffusion):
    with pytest.raises(ValueError, match="action_norm"):
        trained_diffusion.loss(torch.ones(2, COND_DIM), torch.zeros(2, 2, 2))


def test_sample_selection_rules():
    dense = torch.tensor([[1.0, 0.5], [1.02, 0.5], [0.98, 0.52], [1.0, 0.48], [1.0, -0.5], [1.0, -0.52]])
    samples = dense[None, :, None]
    medoid = int(select_sample(samples, "medoid")[0])
    assert medoid in (0, 1, 2, 3)
    assert int(select_sample(samples, "first")[0]) == 0
    picks = {int(select_sample(samples, "random", torch.Generator().manual_seed(s))[0]) for s in range(30)}
    assert len(picks) > 3
    with pytest.raises(ValueError, match="sample_selection"):
        select_sample(samples, "best")
