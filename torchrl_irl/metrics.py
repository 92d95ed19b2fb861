r"""Reward recovery: how well a learned reward agrees with the env's true reward (shared by every IRL method).

An IRL method (GCL, AIRL, GAIL's discriminator reward, MaxEnt IRL) returns a reward ``r̂``; its policy's
score says whether ``r̂`` *can be optimised* into good behaviour, not whether ``r̂`` *is* the task's reward. This
module compares ``r̂`` with the env's reward ``r`` on held-out data the learner never saw -- expert episodes left
out of training and random-policy rollouts, so both good and bad behaviour are covered:

* per transition: Pearson ``ρ(r̂, r)`` and Spearman (Pearson of the ranks, ties averaged), pooled and per source;
* per episode: the same between the learned and the true returns ``Σ_t r̂_t`` and ``Σ_t r_t`` (does ``r̂`` rank
  whole episodes as ``r`` does).

Both correlations are invariant to a positive affine change of ``r̂`` (IRL recovers a reward up to scale and
offset), not to potential shaping: a shaped reward (AIRL's ``f``) correlates less per transition than its
unshaped part (``g``), so evaluate the unshaped reward where there is one. This is the one place that reads the
env reward of expert data -- for evaluation, never for training.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_irl.data.demos import EPISODE_KEY, collect_demos
from torchrl_irl.devices import module_device, to_device
from torchrl_irl.envs import make_env, parse_env_id

logger = logging.getLogger(__name__)

__all__ = [
    "RewardFn",
    "collect_random_transitions",
    "pearson",
    "rank",
    "reward_fn_from_module",
    "reward_recovery",
    "spearman",
]

#: A learned reward: transitions ``[N]`` (TED, root + ``next``) → rewards ``[N]``.
RewardFn = Callable[[TensorDictBase], torch.Tensor]


def rank(x: torch.Tensor) -> torch.Tensor:
    """Ranks ``0 … n−1`` of a 1-D tensor, ties given their average rank (as ``scipy.stats.rankdata − 1``)."""
    x = x.reshape(-1)
    n = x.numel()
    order = torch.argsort(x, stable=True)
    sorted_x = x[order]
    ranks = torch.empty(n, dtype=torch.float64)
    # run-length groups of equal values get the mean of the positions they occupy
    new_group = torch.ones(n, dtype=torch.bool)
    new_group[1:] = sorted_x[1:] != sorted_x[:-1]
    group = torch.cumsum(new_group, 0) - 1
    positions = torch.arange(n, dtype=torch.float64)
    sums = torch.zeros(int(group[-1]) + 1 if n else 0, dtype=torch.float64).index_add_(0, group, positions)
    counts = torch.bincount(group).to(torch.float64)
    ranks[order] = (sums / counts)[group]
    return ranks


def pearson(x: torch.Tensor, y: torch.Tensor) -> float:
    """Pearson correlation of two equal-size tensors (float64); ``NaN`` when either is constant or ``n < 2``."""
    x, y = x.reshape(-1).to(torch.float64), y.reshape(-1).to(torch.float64)
    if x.numel() != y.numel():
        raise ValueError(f"pearson: expected tensors of equal size, got {x.numel()} and {y.numel()}.")
    if x.numel() < 2:
        return math.nan
    xc, yc = x - x.mean(), y - y.mean()
    denom = torch.sqrt((xc * xc).sum() * (yc * yc).sum())
    if denom == 0:
        return math.nan
    return float((xc * yc).sum() / denom)


def spearman(x: torch.Tensor, y: torch.Tensor) -> float:
    """Spearman rank correlation (Pearson of average ranks)."""
    return pearson(rank(x), rank(y))


def reward_fn_from_module(
    module: TensorDictModuleBase,
    out_key: NestedKey,
    *,
    transform: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> RewardFn:
    """Wrap a reward/cost/discriminator network as a :data:`RewardFn` (no gradient, input untouched).

    Args:
        module: reads its ``in_keys`` from the transitions.
        out_key: the output read.

    Keyword Args:
        transform: applied to the output, e.g. ``lambda c: -c`` for a cost network (GCL: ``r̂ = −c_θ``), or
            ``lambda l: learned_reward(l, "gail")`` for a GAIL discriminator.

    Examples:
        >>> from torchrl_irl.rewards.cost import CostNetwork
        >>> fn = reward_fn_from_module(CostNetwork(3, 1, hidden_sizes=(8,)), "cost", transform=lambda c: -c)
    """

    @torch.no_grad()
    def fn(transitions: TensorDictBase) -> torch.Tensor:
        keys = [k if isinstance(k, str) else tuple(k) for k in module.in_keys]
        missing = [k for k in keys if k not in transitions.keys(True)]
        if missing:
            raise KeyError(
                f"reward_fn: the network reads {keys} but {missing} are missing (keys: "
                f"{sorted(map(str, transitions.keys(True, True)))}); normalise evaluation data with the run's "
                "ObsNormStats (ObsNormStats.apply)."
            )
        out = module(to_device(transitions.select(*keys).copy(), module_device(module))).get(out_key)
        out = transform(out) if transform is not None else out
        return out.reshape(transitions.batch_size).cpu()  # a GPU network's rewards, compared on the CPU

    return fn


def collect_random_transitions(env: str | Any, num_episodes: int, *, seed: int) -> TensorDictBase:
    """``num_episodes`` uniformly random episodes in the demo format (``episode`` / ``step`` ids, env reward).

    Args:
        env: a gymnasium id with a continuous (Box) action space -- stepped directly in gymnasium, ~20x faster
            than a TorchRL rollout -- or any TorchRL env (e.g. ``make_env(id)``, rolled out with random actions).
        num_episodes: full episodes (until termination or the time limit).

    Keyword Args:
        seed: seeds the resets and the actions.

    Returns:
        Flat transitions with float32 ``observation``, ``action``, ``episode``, ``step`` and
        ``("next", "observation" | "reward" | "done" | "terminated" | "truncated")``, as
        :func:`~torchrl_irl.data.collect_demos` writes them.
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}.")
    if isinstance(env, str):
        import gymnasium as gym

        if parse_env_id(env)[0] == "gym" and isinstance(gym.spec(env), gym.envs.registration.EnvSpec):
            genv = gym.make(env)
            if isinstance(genv.action_space, gym.spaces.Box):
                return _random_gym_episodes(genv, num_episodes, seed)
            genv.close()
        env = make_env(env)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return collect_demos(None, env, num_episodes, seed=seed, progress=False)


def _random_gym_episodes(env: Any, num_episodes: int, seed: int) -> TensorDictBase:
    import numpy as np
    from tensordict import TensorDict

    env.action_space.seed(seed)
    rows: dict[str, list] = {k: [] for k in ("obs", "act", "ep", "step", "next_obs", "rew", "term", "trunc")}
    for ep in range(num_episodes):
        obs, _ = env.reset(seed=seed + ep)
        step, done = 0, False
        while not done:
            action = env.action_space.sample()
            next_obs, reward, term, trunc, _ = env.step(action)
            for k, v in zip(rows, (obs, action, ep, step, next_obs, reward, term, trunc and not term), strict=True):
                rows[k].append(v)
            obs, step, done = next_obs, step + 1, term or trunc
    env.close()
    n = len(rows["rew"])
    f32 = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.float32)  # noqa: E731
    flag = lambda x: torch.as_tensor(np.asarray(x), dtype=torch.bool).reshape(n, 1)  # noqa: E731
    term, trunc = flag(rows["term"]), flag(rows["trunc"])
    return TensorDict(
        {
            "observation": f32(rows["obs"]).reshape(n, -1),
            "action": f32(rows["act"]).reshape(n, -1),
            EPISODE_KEY: torch.as_tensor(rows["ep"], dtype=torch.int64),
            "step": torch.as_tensor(rows["step"], dtype=torch.int64),
            "next": {
                "observation": f32(rows["next_obs"]).reshape(n, -1),
                "reward": f32(rows["rew"]).reshape(n, 1),
                "done": term | trunc,
                "terminated": term,
                "truncated": trunc,
            },
        },
        batch_size=[n],
    )


def reward_recovery(
    reward_fn: RewardFn,
    sources: Mapping[str, TensorDictBase],
    *,
    true_reward_key: NestedKey = ("next", "reward"),
    episode_key: NestedKey = EPISODE_KEY,
    absorbing_reward: float | None = None,
    horizon: int | None = None,
) -> dict[str, float]:
    """Correlations between a learned reward and the env reward on held-out data, per source and pooled.

    Args:
        reward_fn: the learned reward (:func:`reward_fn_from_module`).
        sources: named flat transition sets ``[N]`` holding the reward network's inputs, the env reward and
            ``episode`` ids, e.g. ``{"expert": held_out_demos, "random": random_rollouts}`` (normalised with the
            run's statistics if the network reads ``observation_norm``).

    Keyword Args:
        true_reward_key: the env reward.
        episode_key: episode ids inside each source (episodes are grouped per source).
        absorbing_reward: for methods that model terminations with an absorbing state (GCL's
            ``−CostNetwork.absorbing_cost``): an episode that terminated after ``L < horizon`` steps adds
            ``(horizon − L)·absorbing_reward`` to its learned return, so that episode returns compare the same
            ``horizon``-step trajectories the method was trained on. ``None`` (default): returns are plain sums.
        horizon: ``H``, with ``absorbing_reward``.

    Returns:
        ``{"<source>/pearson", "<source>/spearman"}`` per source (transition level), ``"all/pearson"``,
        ``"all/spearman"`` (transitions of all sources pooled), ``"episode/pearson"``, ``"episode/spearman"``
        (episode returns of all sources pooled), and ``"all/transitions"``, ``"episode/episodes"`` counts.
        A correlation is ``NaN`` where a reward is constant (e.g. CartPole's +1 per step: only the episode-level
        correlation is informative there).

    Raises:
        ValueError: no source, or a source without transitions.
        KeyError: a source lacks the true reward or the episode ids.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"x": torch.arange(6.0), "episode": torch.tensor([0, 0, 0, 1, 1, 1]),
        ...                  "next": {"reward": 2 * torch.arange(6.0).unsqueeze(-1) + 1}}, [6])
        >>> out = reward_recovery(lambda t: t["x"], {"expert": td})
        >>> round(out["all/pearson"], 6), round(out["episode/spearman"], 6)
        (1.0, 1.0)
    """
    if not sources:
        raise ValueError("sources: expected at least one named transition set (e.g. expert, random), got none.")
    if (absorbing_reward is None) != (horizon is None):
        raise ValueError(
            f"absorbing_reward and horizon go together (the absorbing tail is (horizon − L)·absorbing_reward), got "
            f"absorbing_reward={absorbing_reward}, horizon={horizon}."
        )
    out: dict[str, float] = {}
    learned_all, true_all, ret_learned, ret_true = [], [], [], []
    for name, data in sources.items():
        data = data.reshape(-1)
        if data.shape[0] == 0:
            raise ValueError(f"sources[{name!r}]: no transitions.")
        for key in (true_reward_key, episode_key):
            if key not in data.keys(True):
                raise KeyError(f"sources[{name!r}]: {key!r} missing (keys: {sorted(map(str, data.keys(True, True)))}).")
        learned = reward_fn(data).reshape(-1).to(torch.float64)
        true = data.get(true_reward_key).reshape(-1).to(torch.float64)
        if learned.numel() != true.numel():
            raise ValueError(
                f"reward_fn: expected one reward per transition ({true.numel()}) for {name!r}, got {learned.numel()}."
            )
        out[f"{name}/pearson"] = pearson(learned, true)
        out[f"{name}/spearman"] = spearman(learned, true)
        learned_all.append(learned)
        true_all.append(true)
        _, inverse = torch.unique(data.get(episode_key).reshape(-1), return_inverse=True)
        n_ep = int(inverse.max()) + 1
        episode_learned = torch.zeros(n_ep, dtype=torch.float64).index_add_(0, inverse, learned)
        if absorbing_reward is not None:
            if ("next", "terminated") not in data.keys(True):
                raise KeyError(f"sources[{name!r}]: ('next', 'terminated') missing; needed with absorbing_reward.")
            length = torch.bincount(inverse, minlength=n_ep).to(torch.float64)
            term = torch.zeros(n_ep, dtype=torch.bool).index_put_(
                (inverse,), data.get(("next", "terminated")).reshape(-1).bool(), accumulate=True
            )
            tail = torch.where(term, (horizon - length).clamp_min(0.0), torch.zeros_like(length))
            episode_learned = episode_learned + float(absorbing_reward) * tail
        ret_learned.append(episode_learned)
        ret_true.append(torch.zeros(n_ep, dtype=torch.float64).index_add_(0, inverse, true))
    learned, true = torch.cat(learned_all), torch.cat(true_all)
    out["all/pearson"] = pearson(learned, true)
    out["all/spearman"] = spearman(learned, true)
    out["all/transitions"] = float(learned.numel())
    rl, rt = torch.cat(ret_learned), torch.cat(ret_true)
    out["episode/pearson"] = pearson(rl, rt)
    out["episode/spearman"] = spearman(rl, rt)
    out["episode/episodes"] = float(rl.numel())
    return out
