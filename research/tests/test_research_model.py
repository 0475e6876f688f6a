"""The research model's levers: stop_mode "within_radius" and detach_history_panoramas (which
changes only the gradient)."""

import pytest
import torch

from difnav_policy.model.config import load_config
from difnav_policy.resources import package_share_file
from research.extension import ResearchConfig, ResearchPolicy

from research.tests.helpers import tiny_research_policy
from test_model import feature_batch
from test_training_speed import batch_of, loss_and_grads

torch.set_num_threads(1)


def bundled_research_policy(**overrides) -> ResearchPolicy:
    """test_training_speed's bundled_policy as a ResearchPolicy."""
    torch.manual_seed(0)
    config = load_config(package_share_file("config/bundled.json"), ResearchConfig)
    policy = ResearchPolicy(ResearchConfig.from_dict({**config.to_dict(), **overrides})).train()
    policy.fit_action_stats(torch.tensor([[[-0.6, -0.6]], [[0.6, 0.6]]]))
    return policy


def test_within_radius_trains_and_lowers_its_loss():
    policy = tiny_research_policy(stop_mode="within_radius")
    batch = feature_batch()
    policy.fit_action_stats(batch["action"])
    opt = torch.optim.AdamW(policy.parameters(), lr=3e-3)
    losses = []
    for _ in range(25):
        out = policy.compute_loss(batch, generator=torch.Generator().manual_seed(7))
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(float(out["loss"].detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_within_radius_stop_labels_the_goal_closer_than_the_radius():
    policy = tiny_research_policy(stop_mode="within_radius", stop_radius_m=2.0)
    head = policy.distance_head
    distance = torch.tensor([0.5, 1.9, 2.1, 8.0])
    confident = torch.tensor([20.0, 20.0, -20.0, -20.0])  # right about every label
    assert float(head.loss(confident, distance, torch.zeros(4, dtype=torch.bool))) < 1e-6
    assert float(head.loss(-confident, distance, torch.zeros(4, dtype=torch.bool))) > 10.0
    metres, score, stop = head.decide(confident)
    assert torch.isnan(metres).all()
    assert stop.tolist() == [True, True, False, False]
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(ValueError, match="stop_radius_m"):
            ResearchConfig(stop_radius_m=bad)




def test_detach_history_panoramas_changes_only_the_gradient():
    base = bundled_research_policy(dropout=0.0)
    detached = bundled_research_policy(dropout=0.0, detach_history_panoramas=True)
    detached.load_state_dict(base.state_dict())
    batch = batch_of(base, partial_history=True)
    loss, grads = loss_and_grads(base, batch)
    d_loss, d_grads = loss_and_grads(detached, batch)
    torch.testing.assert_close(d_loss, loss)
    for name in grads:  # everything after the panoramas sees the same values and gradients
        if name.startswith(("action_head.", "distance_head.", "state_encoder.cross_layers.")):
            # up to float32 summation order, which differs by CPU: 1e-5 of the tensor's largest entry
            scale = float(grads[name].abs().max())
            torch.testing.assert_close(d_grads[name], grads[name], rtol=1e-4, atol=1e-5 * scale + 1e-9, msg=name)
    cnn = "state_encoder.depth_cnn.net.0.weight"
    assert not torch.allclose(d_grads[cnn], grads[cnn])  # the past panoramas no longer train the CNN

    # The depth CNN's gradient is exactly the current panoramas' share of the default one.
    full = batch_of(base)
    out_grads = {}

    def capture(policy, key):
        def hook(module, args, out):
            if out.requires_grad:
                out.register_hook(lambda g: out_grads.setdefault(key, g.clone()))
        return policy.state_encoder.depth_cnn.register_forward_hook(hook)

    for policy, key in ((base, "base"), (detached, "detached")):
        handle = capture(policy, key)
        loss_and_grads(policy, full)
        handle.remove()
    b, slots, v = full["pano_rgb"].shape[:3]
    current_share = out_grads["base"].view(b, slots, v, -1)[:, 0].reshape(b * v, -1)
    torch.testing.assert_close(out_grads["detached"], current_share, rtol=1e-3, atol=1e-8)

    # Acting computes no gradient: the same outputs either way; no past point at all works too.
    detached.eval()
    base.eval()
    with torch.no_grad():
        torch.testing.assert_close(detached.state(batch), base.state(batch), rtol=0, atol=0)
    detached.train()
    first = batch_of(base, partial_history=True)
    first["history_mask"][:] = False
    detached.compute_loss(first, generator=torch.Generator().manual_seed(0))["loss"].backward()
