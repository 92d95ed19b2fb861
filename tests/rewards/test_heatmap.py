"""Reward pictures: Pendulum's (θ, θ̇) plane and grid worlds as TensorBoard images."""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule

from torchrl_irl.rewards.heatmap import colour_image, pendulum_reward_grid, pendulum_true_reward_grid
from torchrl_irl.rewards.transform import LearnedReward


class _TrueCost(torch.nn.Module):
    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        theta = torch.atan2(obs[..., 1:2], obs[..., 0:1])
        return -(theta.pow(2) + 0.1 * obs[..., 2:3].pow(2) + 0.001 * action.pow(2))


def test_pendulum_grid_matches_the_true_reward_layout():
    net = TensorDictModule(_TrueCost(), in_keys=["observation", "action"], out_keys=["reward_g"])
    grid = pendulum_reward_grid(LearnedReward(net, form="g"), size=33, actions=(0.0,))
    true = pendulum_true_reward_grid(size=33)
    torch.testing.assert_close(grid, true, atol=1e-4, rtol=0)
    # upright and still (centre column θ = 0, centre row θ̇ = 0) is the best state; hanging down is the worst
    assert int(true.argmax()) == 16 * 33 + 16 and math.isclose(float(true.max()), 0.0, abs_tol=1e-9)


def test_colour_image_is_white_at_the_mean_red_high_blue_low():
    img = colour_image(torch.tensor([[-1.0, 0.0, 1.0]]), scale=2)
    assert img.shape == (3, 2, 6) and img.dtype == torch.uint8
    low, mid, high = img[:, 0, 0], img[:, 0, 2], img[:, 0, 4]
    assert mid.tolist() == [255, 255, 255]
    assert high[0] == 255 and high[2] < 255 and low[2] == 255 and low[0] < 255
