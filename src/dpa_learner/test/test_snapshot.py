import copy

import numpy as np
import torch
from torch.distributions import Normal

from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import PolicySnapshot, gaussian_kl

OBS = torch.as_tensor(np.random.default_rng(0).normal(size=(64, 17)), dtype=torch.float32)


def test_kl_is_zero_for_identical_distributions():
    mean = torch.randn(10, 6, generator=torch.Generator().manual_seed(0))
    std = torch.rand(10, 6, generator=torch.Generator().manual_seed(1)) + 0.1
    assert gaussian_kl(mean, std, mean.clone(), std.clone()).abs() < 1e-6


def test_kl_matches_a_monte_carlo_estimate_under_the_anchor():
    anchor_mean, anchor_std = torch.tensor([[0.0, 1.0, -0.5]]), torch.tensor([[0.5, 1.0, 0.3]])
    mean, std = torch.tensor([[0.4, 0.0, -0.5]]), torch.tensor([[1.0, 0.7, 0.6]])
    # KL(anchor || theta) = E_{x ~ anchor}[log anchor(x) - log theta(x)]
    anchor, theta = Normal(anchor_mean, anchor_std), Normal(mean, std)
    x = anchor_mean + anchor_std * torch.randn(
        400_000, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64
    )
    monte_carlo = (anchor.log_prob(x) - theta.log_prob(x)).sum(-1).mean()
    closed_form = gaussian_kl(anchor_mean, anchor_std, mean, std)
    assert abs(closed_form.item() - monte_carlo.item()) < 0.01
    assert closed_form.item() > 0.5  # far from zero, so the comparison means something


def test_kl_is_asymmetric_in_the_anchors_direction():
    # A narrow anchor inside a wide policy is cheap (the policy covers it); the reverse is not.
    narrow = (torch.zeros(1, 1), torch.full((1, 1), 0.1))
    wide = (torch.zeros(1, 1), torch.full((1, 1), 1.0))
    kl_narrow_anchor = gaussian_kl(*narrow, *wide)  # log 10 + 0.01/2 - 0.5 = 1.81
    kl_wide_anchor = gaussian_kl(*wide, *narrow)  # log 0.1 + 1/0.02 - 0.5 = 47.2
    assert abs(kl_narrow_anchor.item() - (np.log(10) + 0.005 - 0.5)) < 1e-5
    assert abs(kl_wide_anchor.item() - (np.log(0.1) + 50 - 0.5)) < 1e-4


def test_kl_sums_over_action_dims_and_averages_over_states():
    anchor_mean = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    ones = torch.ones(2, 2)
    # Only state 0, dim 0 differs: KL there is 1/2; summed over dims, averaged over 2 states.
    assert abs(gaussian_kl(anchor_mean, ones, torch.zeros(2, 2), ones).item() - 0.25) < 1e-7


def anchor_and_policy() -> tuple[PolicySnapshot, ActorCritic]:
    policy = ActorCritic(17, 6, seed=0)
    anchor_policy = copy.deepcopy(policy)
    with torch.no_grad():
        anchor_policy.actor_mean[-1].bias += torch.tensor([0.5, -0.5, 0.3, -0.3, 0.2, 0.4])
        anchor_policy.actor_log_std -= 0.4
    return PolicySnapshot(anchor_policy), policy


def test_the_penalty_gradient_pulls_theta_toward_the_anchor():
    anchor, policy = anchor_and_policy()
    target = anchor.distribution(OBS)

    def penalty() -> torch.Tensor:
        dist = policy.distribution(OBS)
        return gaussian_kl(target.mean, target.stddev, dist.mean, dist.stddev)

    lam = 2.0
    mean_before = policy.distribution(OBS).mean.detach()
    kl_before = penalty().item()
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-2)
    optimizer.zero_grad()
    (lam * penalty()).backward()
    optimizer.step()
    mean_after = policy.distribution(OBS).mean.detach()

    assert penalty().item() < kl_before - 1e-3
    gap_before = (target.mean - mean_before).abs().mean(0)
    gap_after = (target.mean - mean_after).abs().mean(0)
    assert torch.all(gap_after < gap_before), (gap_before, gap_after)  # every action dim closer
    assert policy.actor_log_std.detach().mean() < 0  # and the std shrinks toward the anchor's
    assert all(p.grad is None for p in anchor.policy.parameters())  # the anchor itself is frozen


def test_snapshot_keeps_its_own_normaliser_and_weights():
    policy = ActorCritic(17, 6, seed=0)
    policy.obs_normalizer.update(OBS)
    with torch.no_grad():
        policy.actor_mean[-1].weight.mul_(100)  # so that the means depend visibly on the obs
    snapshot = PolicySnapshot(policy)
    before = snapshot.distribution(OBS)
    live_before = policy.distribution(OBS).mean.detach()

    policy.obs_normalizer.update(OBS * 5 + 3)  # the live normaliser moves on (a new task)
    with torch.no_grad():
        policy.actor_log_std += 1.0
    after = snapshot.distribution(OBS)

    assert not torch.allclose(policy.distribution(OBS).mean, live_before)  # the live policy changed
    assert torch.equal(after.mean, before.mean) and torch.equal(after.stddev, before.stddev)


def test_snapshot_state_dict_round_trip():
    policy = ActorCritic(17, 6, seed=2)
    policy.obs_normalizer.update(OBS)
    copy_ = PolicySnapshot.from_state_dict(PolicySnapshot(policy).state_dict())
    assert torch.equal(copy_.distribution(OBS).mean, policy.distribution(OBS).mean)
    assert torch.equal(copy_.policy.obs_normalizer.mean, policy.obs_normalizer.mean)
