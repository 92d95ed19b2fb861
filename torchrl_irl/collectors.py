"""The lean on-policy collector for gymnasium ids (the recipes' ``collector=lean``).

:class:`GymVectorCollector` steps ``num_envs`` gymnasium envs in-process and runs the policy on plain tensors
through the actor's own modules (:class:`~torchrl_irl.modules.TensorActor`): no TensorDict, transform or spec
check per step. It yields the TED batches TorchRL's ``Collector`` would (same keys, ``terminated`` and
``truncated`` apart) and checkpoints the interrupted episodes so that a resumed run continues them bitwise. Any
TorchRL collector can be used in its place (dm-control ids, other envs): see
:func:`torchrl_irl.trainers.builders.build_collector`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import ProbabilisticTensorDictSequential

from torchrl_irl.devices import to_device
from torchrl_irl.envs import NORM_KEY, ObsNormStats, episode_seed
from torchrl_irl.modules import TensorActor

logger = logging.getLogger(__name__)

__all__ = ["GymVectorCollector"]


class GymVectorCollector:
    """A lean on-policy collector over ``num_envs`` gymnasium envs, yielding TED batches ``[num_envs, steps]``.

    Same data as TorchRL's ``Collector`` on ``make_env(env_id, obs_norm=...)`` with a random-exploration
    ``ProbabilisticActor``: raw float32 ``observation``, ``observation_norm`` (frozen statistics), the sampled
    ``action`` and its ``action_log_prob``, and under ``"next"``: ``observation``, ``observation_norm``,
    ``reward`` (the env's), ``done``, ``terminated``, ``truncated`` (time limits are truncations, never
    terminations), ``episode_reward`` (return so far) and ``step_count``. After an episode ends the env is reset
    and the next row's root observation is the reset observation, as in TorchRL.

    Faster than the generic path because nothing but the env steps and one network call happen per step: no
    TensorDict, transform or spec check per step.

    Episodes are seeded one by one (episode ``k`` of the run resets with a seed drawn from ``(seed, k)``), and
    the state dict holds each env's episode seed and the actions taken since its reset; loading it replays them,
    so a resumed run continues the interrupted episodes bitwise (and checks that it did).

    Args:
        env_id: a gymnasium id (``"Pendulum-v1"``, ``"HalfCheetah-v5"``).
        policy: the actor (:class:`TensorActor` structure), sampled from (exploration "random").

    Keyword Args:
        num_envs: envs stepped in lock-step.
        frames_per_batch: frames per batch, a multiple of ``num_envs``.
        total_frames: stop after this many frames (``-1``: never).
        obs_norm: frozen observation statistics; the policy then reads ``observation_norm``.
        seed: seeds the episodes (and nothing else: actions use torch's global generator, as TorchRL's).
        make_env_fn: ``env_id -> gymnasium.Env`` (default ``gymnasium.make``).
        device: where the policy runs and the batches are delivered (``None``: the CPU). The envs step on the CPU:
            each step's observations move to the device and the actions back; the batch moves once, at the end.

    Examples:
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor
        >>> actor = make_actor(make_env("Pendulum-v1").action_spec, 3, hidden_sizes=(16,))
        >>> collector = GymVectorCollector("Pendulum-v1", actor, num_envs=2, frames_per_batch=8, total_frames=16)
        >>> [tuple(batch.batch_size) for batch in collector]
        [(2, 4), (2, 4)]
    """

    def __init__(
        self,
        env_id: str,
        policy: ProbabilisticTensorDictSequential,
        *,
        num_envs: int,
        frames_per_batch: int,
        total_frames: int = -1,
        obs_norm: ObsNormStats | None = None,
        seed: int = 0,
        make_env_fn: Callable[[str], Any] | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        import gymnasium as gym

        if num_envs < 1 or frames_per_batch % num_envs:
            raise ValueError(
                f"frames_per_batch ({frames_per_batch}) must be a positive multiple of num_envs ({num_envs})."
            )
        self.env_id = env_id
        self.actor = TensorActor(policy)
        if obs_norm is None and self.actor.in_key != "observation":
            raise ValueError(
                f"GymVectorCollector: the policy reads {self.actor.in_key!r} but no obs_norm was given; pass the "
                "ObsNormStats the policy was built for (or build it on 'observation')."
            )
        make = make_env_fn or gym.make
        self.envs = [make(env_id) for _ in range(num_envs)]
        space = self.envs[0].action_space
        self.discrete = isinstance(space, gym.spaces.Discrete)
        self.num_envs = num_envs
        self.steps = frames_per_batch // num_envs
        self.frames_per_batch = frames_per_batch
        self.total_frames = total_frames
        self.obs_norm = obs_norm
        self.seed = int(seed)
        self.device = device
        self.frames = 0
        self._episodes_started = 0
        self._episode_seeds = [0] * num_envs
        self._actions: list[list[np.ndarray]] = [[] for _ in range(num_envs)]
        self._ep_return = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)
        self._obs = np.stack([self._reset(i) for i in range(num_envs)])

    # ------------------------------------------------------------------ episodes
    def _reset(self, i: int) -> np.ndarray:
        seed = episode_seed(self.seed, self._episodes_started)
        self._episodes_started += 1
        self._episode_seeds[i] = seed
        self._actions[i] = []
        self._ep_return[i] = 0.0
        self._ep_len[i] = 0
        obs, _ = self.envs[i].reset(seed=seed)
        return np.asarray(obs, dtype=np.float32)

    def _normalise(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_norm.loc) / self.obs_norm.scale

    def _env_action(self, action: np.ndarray) -> Any:
        if not self.discrete:
            return action
        # one-hot (TorchRL's default discrete encoding) or an index
        return int(np.argmax(action)) if action.ndim >= 1 and action.size > 1 else int(action.reshape(()))

    # ------------------------------------------------------------------ iteration
    def __iter__(self) -> Iterator[TensorDict]:
        while self.total_frames < 0 or self.frames < self.total_frames:
            yield self.next_batch()

    def __len__(self) -> int:
        if self.total_frames < 0:
            raise TypeError("an endless collector (total_frames=-1) has no length.")
        return math.ceil(max(self.total_frames - self.frames, 0) / self.frames_per_batch)

    @torch.no_grad()
    def next_batch(self) -> TensorDict:
        """Collect one batch of ``frames_per_batch`` frames."""
        n, t_max = self.num_envs, self.steps
        obs_dim = self._obs.shape[-1]
        obs = np.empty((n, t_max, obs_dim), dtype=np.float32)
        next_obs = np.empty_like(obs)
        reward = np.empty((n, t_max, 1), dtype=np.float32)
        terminated = np.zeros((n, t_max, 1), dtype=bool)
        truncated = np.zeros((n, t_max, 1), dtype=bool)
        ep_reward = np.empty((n, t_max, 1), dtype=np.float32)
        step_count = np.empty((n, t_max, 1), dtype=np.int64)
        actions, params = [], []
        actor = self.actor
        for t in range(t_max):
            cur = torch.from_numpy(self._obs)
            action, p = actor.sample(to_device(self._normalise(cur) if self.obs_norm is not None else cur, self.device))
            actions.append(action)
            params.append(p)
            act_np = action.cpu().numpy()  # the envs step on the CPU
            obs[:, t] = self._obs
            for i, env in enumerate(self.envs):
                o, r, term, trunc, _ = env.step(self._env_action(act_np[i]))
                self._actions[i].append(act_np[i])  # a row of this step's fresh array: no copy needed
                self._ep_return[i] += r
                self._ep_len[i] += 1
                next_obs[i, t] = o
                reward[i, t, 0] = r
                terminated[i, t, 0] = term
                truncated[i, t, 0] = trunc and not term
                ep_reward[i, t, 0] = self._ep_return[i]
                step_count[i, t, 0] = self._ep_len[i]
                self._obs[i] = self._reset(i) if (term or trunc) else o
        self.frames += n * t_max
        # The log-probability under the collecting policy, by the distribution itself, once for the batch.
        action = torch.stack(actions, 1)
        dist = actor.dist_from({k: torch.stack([p[k] for p in params], 1) for k in params[0]})
        log_prob = dist.log_prob(action)
        return self._to_tensordict(
            obs, next_obs, reward, terminated, truncated, ep_reward, step_count, action, log_prob
        )

    def _to_tensordict(self, obs, next_obs, reward, terminated, truncated, ep_reward, step_count, action, log_prob):
        n, t_max = self.num_envs, self.steps
        obs_t, next_obs_t = torch.from_numpy(obs), torch.from_numpy(next_obs)
        term_t, trunc_t = torch.from_numpy(terminated), torch.from_numpy(truncated)
        nxt = {
            "observation": next_obs_t,
            "reward": torch.from_numpy(reward),
            "done": term_t | trunc_t,
            "terminated": term_t,
            "truncated": trunc_t,
            "episode_reward": torch.from_numpy(ep_reward),
            "step_count": torch.from_numpy(step_count),
        }
        root = {
            "observation": obs_t,
            self.actor.action_key: action,
            self.actor.log_prob_key: log_prob,
        }
        if self.obs_norm is not None:
            root[NORM_KEY] = self._normalise(obs_t)
            nxt[NORM_KEY] = self._normalise(next_obs_t)
        root["next"] = TensorDict(nxt, batch_size=[n, t_max])
        return to_device(TensorDict(root, batch_size=[n, t_max]), self.device)  # once per batch

    # ------------------------------------------------------------------ TorchRL collector API
    def update_policy_weights_(self, *args: object, **kwargs: object) -> None:
        """No-op: the collector runs the trained actor module itself."""

    def shutdown(self) -> None:
        for env in self.envs:
            env.close()

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "frames": self.frames,
            "episodes_started": self._episodes_started,
            "episode_seeds": list(self._episode_seeds),
            "actions": [torch.as_tensor(np.stack(a)) if a else torch.zeros(0) for a in self._actions],
            "observation": torch.from_numpy(self._obs.copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the counters and each env's episode in progress (reset with its seed, replay its actions).

        Raises:
            RuntimeError: if the replayed observation differs from the saved one (a non-deterministic env, or a
                checkpoint from another env or version).
        """
        if len(state["episode_seeds"]) != self.num_envs:
            raise ValueError(
                f"GymVectorCollector: the checkpoint holds {len(state['episode_seeds'])} envs, this collector "
                f"{self.num_envs}; resume with the same num_envs."
            )
        for i, env in enumerate(self.envs):
            seed = int(state["episode_seeds"][i])
            o, _ = env.reset(seed=seed)
            ret, length = 0.0, 0
            acts = state["actions"][i].numpy()
            for a in acts:
                o, r, _, _, _ = env.step(self._env_action(a))
                ret += r
                length += 1
            self._episode_seeds[i] = seed
            self._actions[i] = list(acts)
            self._ep_return[i] = ret
            self._ep_len[i] = length
            self._obs[i] = np.asarray(o, dtype=np.float32)
        saved = state["observation"].numpy()
        if not np.array_equal(saved, self._obs):
            raise RuntimeError(
                f"GymVectorCollector: replaying the saved actions in {self.env_id} did not reproduce the saved "
                "observations (max abs diff "
                f"{float(np.abs(saved - self._obs).max()):.3g}); the env is not deterministic under its reset "
                "seed, or the checkpoint comes from another env/version. Start a fresh run."
            )
        self.seed = int(state["seed"])
        self.frames = int(state["frames"])
        self._episodes_started = int(state["episodes_started"])
