"""Pictures of a learned reward: Pendulum's (θ, θ̇) plane and tabular grid worlds, as images for TensorBoard.

No plotting library needed: :func:`colour_image` maps a 2-D grid to an RGB ``uint8`` image (diverging blue ↔
white ↔ red, white at 0 after centring), ready for ``SummaryWriter.add_image`` (the recipes log
``reward/heatmap`` and ``reward/heatmap_true``).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict

__all__ = ["colour_image", "pendulum_reward_grid", "pendulum_true_reward_grid"]


def colour_image(grid: torch.Tensor, *, scale: int = 4, centre: bool = True) -> torch.Tensor:
    """An RGB ``uint8`` image ``[3, H·scale, W·scale]`` of ``grid`` ``[H, W]``: blue (low) → white → red (high).

    With ``centre`` the values are standardised first (mean 0: a learned reward is defined up to a constant),
    then clipped at 2.5 standard deviations, so that two rewards of different offsets and scales compare.

    Examples:
        >>> colour_image(torch.tensor([[0.0, 1.0], [2.0, 3.0]]), scale=1).shape
        torch.Size([3, 2, 2])
    """
    if grid.ndim != 2:
        raise ValueError(f"grid: expected a [H, W] tensor, got shape {tuple(grid.shape)}.")
    x = grid.detach().to(torch.float64)
    x = x - x.mean() if centre else x
    lim = float(x.std()) * 2.5 if centre else float(x.abs().max())
    t = (x / (lim if lim > 0 else 1.0)).clamp(-1.0, 1.0)
    pos, neg = t.clamp_min(0.0), (-t).clamp_min(0.0)
    rgb = torch.stack([1.0 - neg, 1.0 - pos - neg, 1.0 - pos])  # red = 1 - neg, blue = 1 - pos, green fades both
    img = (rgb * 255).round().to(torch.uint8)
    return img.repeat_interleave(scale, 1).repeat_interleave(scale, 2)


def _pendulum_states(size: int, max_speed: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    theta = torch.linspace(-math.pi, math.pi, size)
    theta_dot = torch.linspace(max_speed, -max_speed, size)  # image rows top to bottom: fast positive first
    th, thd = torch.meshgrid(theta, theta_dot, indexing="xy")  # [rows θ̇, columns θ]
    return th, thd, torch.stack([th.cos(), th.sin(), thd], -1)


@torch.no_grad()
def pendulum_reward_grid(
    reward, *, size: int = 64, max_speed: float = 8.0, actions: tuple[float, ...] = (-2.0, -1.0, 0.0, 1.0, 2.0)
) -> torch.Tensor:
    """A learned reward over Pendulum-v1's state plane, ``[size, size]``: columns θ ∈ [−π, π] (0 = upright),
    rows θ̇ from ``max_speed`` (top) to ``−max_speed``, averaged over ``actions``.

    ``reward`` is a :class:`~torchrl_irl.rewards.transform.LearnedReward` reading raw keys (e.g. from
    :meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run`); each transition is ``(s, a, s' = s)``, not
    terminated, with ``action_log_prob = 0`` (for forms that read it the picture is then ``f`` or ``−c`` alone).
    """
    _, _, obs = _pendulum_states(size, max_speed)
    flat = obs.reshape(-1, 3)
    n = flat.shape[0]
    total = torch.zeros(n, 1)
    for a in actions:
        td = TensorDict(
            {
                "observation": flat,
                "action": torch.full((n, 1), float(a)),
                "action_log_prob": torch.zeros(n, 1),
                "step": torch.zeros(n, dtype=torch.int64),
                "next": {
                    "observation": flat,
                    "terminated": torch.zeros(n, 1, dtype=torch.bool),
                    "truncated": torch.zeros(n, 1, dtype=torch.bool),
                    "done": torch.zeros(n, 1, dtype=torch.bool),
                    "step_count": torch.ones(n, 1, dtype=torch.int64),
                    "reward": torch.zeros(n, 1),
                },
            },
            batch_size=[n],
        )
        total += reward.compute_reward(td).reshape(n, 1)
    return (total / len(actions)).reshape(size, size)


def pendulum_true_reward_grid(*, size: int = 64, max_speed: float = 8.0) -> torch.Tensor:
    """Pendulum-v1's own reward ``−(θ² + 0.1·θ̇² + 0.001·a²)`` at ``a = 0`` on the grid of :func:`pendulum_reward_grid`."""
    th, thd, _ = _pendulum_states(size, max_speed)
    return -(th.pow(2) + 0.1 * thd.pow(2))
