"""The DAgger mixing rule: alpha 0 and 1, the expert fraction over many decisions, missing labels."""

import math

import pytest

from difnav_policy.dagger.mixing import Action, DaggerMixer, alpha_for_round

POLICY = Action((1.0, 0.0, 0.0), stop=False)
EXPERT = Action((0.0, 1.0, 0.0), stop=False)


def test_alpha_zero_always_executes_the_policy_but_keeps_the_label():
    mixer = DaggerMixer(0.0, seed=1)
    for _ in range(200):
        decision = mixer.mix(POLICY, EXPERT)
        assert decision.executed == POLICY and not decision.expert_executed and decision.label_valid
    assert mixer.expert_fraction == 0.0


def test_alpha_one_always_executes_the_expert():
    mixer = DaggerMixer(1.0, seed=1)
    assert all(mixer.mix(POLICY, EXPERT).executed == EXPERT for _ in range(200))
    assert mixer.expert_fraction == 1.0


@pytest.mark.parametrize("alpha", [0.10, 0.25, 0.50, 0.75])
def test_expert_fraction_matches_alpha_within_a_binomial_bound(alpha):
    n = 4000
    mixer = DaggerMixer(alpha, seed=123)
    for _ in range(n):
        mixer.mix(POLICY, EXPERT)
    # 4.5 standard deviations of a binomial proportion: fails by chance with p < 1e-5.
    bound = 4.5 * math.sqrt(alpha * (1 - alpha) / n)
    assert abs(mixer.expert_fraction - alpha) < bound


def test_missing_label_runs_the_policy_and_is_marked_invalid():
    mixer = DaggerMixer(1.0, seed=0)
    decision = mixer.mix(POLICY, None)
    assert decision.executed == POLICY
    assert not decision.label_valid and not decision.expert_executed


def test_same_seed_same_choices_even_with_missing_labels():
    a, b = DaggerMixer(0.5, seed=9), DaggerMixer(0.5, seed=9)
    labels = [EXPERT if i % 7 else None for i in range(100)]
    assert [a.mix(POLICY, label).expert_executed for label in labels] == \
           [b.mix(POLICY, label).expert_executed for label in labels]


def test_alpha_outside_unit_interval_is_refused():
    with pytest.raises(ValueError, match="alpha"):
        DaggerMixer(1.5)


def test_alpha_schedule():
    assert alpha_for_round(0.1, 3) == pytest.approx(0.1)
    assert alpha_for_round(1.0, 2, decay=0.75) == pytest.approx(0.5625)
