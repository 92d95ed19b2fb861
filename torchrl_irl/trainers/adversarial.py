"""The adversarial imitation loop shared by GAIL and AIRL: the only place that knows the order of the steps.

One iteration, data flowing one way::

    collector ──batch──▶ discriminator updates ◀── expert demos (same frozen ObsNormStats as the agent's env)
                          │   (uniform samples of the agent batch and of the demos)
                          ▼
              LearnedReward relabels the whole batch: ("next","reward") learned, env reward → ("next","env_reward")
                          ▼
                         GAE ──▶ policy update (ClipPPOLoss or TRPOLoss) ──▶ the collector's policy (same module)

The discriminator never sees the env reward; the policy optimiser never knows the reward was learned. The
expert's env reward is removed from the demos when :class:`AdversarialTrainer` is built, so no step can read it
(the recipe tests poison it with NaN).

Pieces (each usable on its own):

* :class:`GymVectorCollector` -- a lean on-policy collector for gymnasium ids: ``num_envs`` envs stepped
  in-process, the policy run on plain tensors through the actor's own modules and distribution class, TED
  batches ``[num_envs, steps]`` with the keys TorchRL's ``Collector`` + :func:`~torchrl_irl.envs.make_env` emit.
  Its ``state_dict`` makes a resumed run continue the interrupted episodes exactly (reset seed + action replay).
  Any TorchRL ``Collector`` can be used instead (dm-control ids, other envs).
* :class:`DiscriminatorUpdate` -- ``num_updates`` optimiser steps of a GAIL/AIRL discriminator loss.
* :class:`PPOUpdate` -- epochs of minibatch SGD on TorchRL's :class:`~torchrl.objectives.ClipPPOLoss`, with a
  tensor-level fast path that computes exactly ClipPPOLoss's objective without per-minibatch TensorDicts.
* :class:`TRPOUpdate` -- :meth:`TRPOLoss.policy_step <torchrl_irl.objectives.trpo.TRPOLoss.policy_step>` and a
  separate value fit.
* :class:`AdversarialTrainer` -- the loop, with stage timings, logging, periodic evaluation and checkpoints.

Note:
    **Variable horizons.** Under episodes that can *terminate* (Hopper falls, CartPole drops the pole) the sign
    of the learned reward carries an incentive the expert never showed: GAIL's ``−log(1 − D) > 0`` pays for
    every extra step (survival bias), ``log D < 0`` pays for ending early, and a running "standard"
    normalisation flips between the two as its mean moves (Kostrikov et al. 2019, arXiv:1809.02925; imitation's
    "variable horizon" pitfall). :class:`AdversarialTrainer` therefore raises on the first termination it sees
    (in the demos or in a batch) unless ``allow_variable_horizon=True``; the recipes expose it as
    ``allow_variable_horizon=``. The cure is an absorbing state after each termination whose reward the
    discriminator learns like any other (Kostrikov et al.'s remedy): give ``LearnedReward`` an
    :class:`~torchrl_irl.rewards.absorbing.AbsorbingState` (the recipes do, ``absorbing_state=true``) and the
    trainer counts its occupancy on every batch (``observe_agent``, before the discriminator step). Time-limit
    truncations are not terminations: GAE bootstraps through them and AIRL keeps ``h(s')``.
"""

from __future__ import annotations

import logging
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import distributions as D
from torchrl.objectives import ClipPPOLoss
from tqdm import tqdm

from torchrl_irl.envs import NORM_KEY, ObsNormStats
from torchrl_irl.eval import _episode_seed
from torchrl_irl.objectives.trpo import TRPOLoss, analytic_entropy
from torchrl_irl.rewards.transform import LearnedReward

logger = logging.getLogger(__name__)

__all__ = [
    "AdversarialState",
    "AdversarialTrainer",
    "DiscriminatorUpdate",
    "GymVectorCollector",
    "NonFiniteGuard",
    "PPOUpdate",
    "StageTimer",
    "TRPOUpdate",
    "TensorActor",
    "build_collector",
    "build_policy_update",
    "check_fixed_horizon",
]

#: Names of the stages of one iteration, in order (the throughput breakdown).
STAGES = ("collect", "discriminator", "relabel", "gae", "policy", "eval", "log_checkpoint")


# ----------------------------------------------------------------------------------------------------------------
# Timing
# ----------------------------------------------------------------------------------------------------------------


class StageTimer:
    """Accumulates wall-clock and CPU (process) seconds per named stage (``with timer("gae"): ...``).

    CPU time is what the benchmark reports beside wall time: on a shared machine wall time also counts the
    other processes' turns, process time does not.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self.cpu_totals: dict[str, float] = defaultdict(float)
        self.last: dict[str, float] = {}
        self.last_cpu: dict[str, float] = {}
        self._name: str | None = None
        self._t0 = 0.0
        self._c0 = 0.0

    def __call__(self, name: str) -> StageTimer:
        self._name = name
        return self

    def __enter__(self) -> StageTimer:
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        dt, dc = time.perf_counter() - self._t0, time.process_time() - self._c0
        self.totals[self._name] += dt
        self.cpu_totals[self._name] += dc
        self.last[self._name] = dt
        self.last_cpu[self._name] = dc

    def reset(self) -> None:
        for d in (self.totals, self.cpu_totals, self.last, self.last_cpu):
            d.clear()


# ----------------------------------------------------------------------------------------------------------------
# The actor on plain tensors
# ----------------------------------------------------------------------------------------------------------------


class TensorActor:
    """A TorchRL probabilistic actor run on plain tensors, with its own modules and distribution class.

    ``ProbabilisticActor(TensorDictModule(net, in_keys=[obs], out_keys=params), distribution_class, kwargs)`` is
    ``dist = distribution_class(**params(net(obs)), **kwargs)``; this class calls exactly that, without building a
    TensorDict, so that a per-step policy call or a per-minibatch loss costs only the network and the
    distribution. The parameters are the actor's (shared, not copied).

    For TorchRL's :class:`~torchrl.modules.TanhNormal` (the continuous actor of
    :func:`~torchrl_irl.networks.make_actor`) two hot paths skip the distribution object:

    * :meth:`sample` draws ``affine(safe_tanh(torch.normal(loc, scale)))`` -- the very calls
      ``TanhNormal.sample`` makes, so the actions are bitwise those of the distribution for the same generator
      state (tested);
    * :meth:`log_prob_fn` inverts the tanh once per batch (actions are data: no gradient flows through them) and
      returns ``log π(a|s) = Σ log N(u; loc, scale) − C(a)``, with ``u = atanh(...)`` and the Jacobian term ``C``
      computed once by ``TanhNormal`` itself; per minibatch only the Gaussian term is evaluated.

    Other distributions (categorical, ...) go through the distribution object.

    Args:
        actor: a two-module probabilistic actor as built by :func:`torchrl_irl.networks.make_actor`.

    Raises:
        TypeError: for an actor of another structure (use TorchRL's ``Collector`` and ``ClipPPOLoss`` paths).
    """

    def __init__(self, actor: ProbabilisticTensorDictSequential) -> None:
        from torchrl.modules import TanhNormal

        modules = getattr(actor, "module", None)
        ok = isinstance(actor, ProbabilisticTensorDictSequential) and modules is not None and len(modules) == 2
        if ok:
            params, prob = modules[0], modules[-1]
            ok = isinstance(params, TensorDictModule) and len(params.in_keys) == 1 and hasattr(prob, "dist_keys")
        if not ok:
            raise TypeError(
                "TensorActor: expected ProbabilisticActor(TensorDictModule(net, in_keys=[observation], "
                f"out_keys=[...]), distribution_class=...) as make_actor builds, got {type(actor).__name__}. Use "
                "collector='torchrl' and ppo_fast_path=false for other actors."
            )
        self.actor = actor
        self.net = params.module
        self.in_key = params.in_keys[0]
        self.param_keys = list(params.out_keys)
        missing = [k for k in prob.in_keys if k not in self.param_keys]
        if missing:
            raise TypeError(f"TensorActor: the distribution reads {missing}, which the network does not write.")
        self._dist_args = [
            (dk[-1] if isinstance(dk, tuple) else dk, self.param_keys.index(ik))
            for dk, ik in zip(prob.dist_keys, prob.in_keys, strict=True)
        ]
        self.distribution_class = prob.distribution_class
        self.distribution_kwargs = dict(prob.distribution_kwargs)
        self.log_prob_key = getattr(prob, "log_prob_key", "action_log_prob")
        self.action_key = prob.out_keys[0]
        names = [name for name, _ in self._dist_args]
        self.tanh_normal = (
            self.distribution_class is TanhNormal
            and sorted(names) == ["loc", "scale"]
            and set(self.distribution_kwargs) <= {"low", "high"}
        )
        if self.tanh_normal:
            low = torch.as_tensor(self.distribution_kwargs.get("low", -1.0))
            high = torch.as_tensor(self.distribution_kwargs.get("high", 1.0))
            self._affine = bool((high != 1.0).any() or (low != -1.0).any())
            self._affine_loc, self._affine_scale = (high + low) / 2, (high - low) / 2

    def params(self, observation: torch.Tensor) -> dict[str, torch.Tensor]:
        """The distribution's keyword arguments (e.g. ``loc``, ``scale``) at ``observation``, with autograd."""
        out = self.net(observation)
        if isinstance(out, torch.Tensor):
            out = (out,)
        return {name: out[i] for name, i in self._dist_args}

    def dist_from(self, params: dict[str, torch.Tensor]) -> D.Distribution:
        return self.distribution_class(**params, **self.distribution_kwargs)

    def dist(self, observation: torch.Tensor) -> D.Distribution:
        """The policy's distribution at ``observation`` (the actor's ``in_key`` value), with autograd."""
        return self.dist_from(self.params(observation))

    @torch.no_grad()
    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """A random action at ``observation`` and the distribution parameters it was drawn from."""
        params = self.params(observation)
        if not self.tanh_normal:
            return self.dist_from(params).sample(), params
        # TanhNormal.sample: Normal.sample (torch.normal), SafeTanhTransform (tanh clamped to 1 - resolution),
        # then the affine map to [low, high] when the bounds are not [-1, 1].
        u = torch.normal(params["loc"], params["scale"])
        lim = 1.0 - torch.finfo(u.dtype).resolution
        x = u.tanh().clamp(-lim, lim)
        if self._affine:
            x = self._affine_loc + self._affine_scale * x
        return x, params

    @torch.no_grad()
    def prepare_log_prob(self, action: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-batch constants of ``log π(action | ·)``: for a TanhNormal the inverse tanh ``u`` and the Jacobian term.

        Actions are data (no gradient flows through them), so ``u = atanh(...)`` and
        ``C(a) = log N(u; 0, 1) − log π(a | loc=0, scale=1)`` (the tanh/affine log-det-Jacobian, computed by
        ``TanhNormal`` itself) are computed once for all rows.
        """
        if not self.tanh_normal:
            return {"action": action}
        zeros = torch.zeros_like(action)
        ref = self.dist_from({"loc": zeros, "scale": torch.ones_like(action)})
        u = action
        for transform in reversed(ref.transforms):
            u = transform.inv(u)
        jacobian = D.Normal(zeros, 1.0).log_prob(u).sum(-1) - ref.log_prob(action)
        return {"u": u, "jacobian": jacobian}

    def log_prob(self, observation: torch.Tensor, prepared: dict[str, torch.Tensor]) -> torch.Tensor:
        """``log π(a|s)`` from :meth:`prepare_log_prob`'s rows (indexed like ``observation``), with autograd."""
        if not self.tanh_normal:
            return self.dist(observation).log_prob(prepared["action"])
        p = self.params(observation)
        loc, scale = p["loc"], p["scale"]
        # torch.distributions.Normal.log_prob, term by term, summed over the action dimensions.
        normal = -((prepared["u"] - loc) ** 2) / (2 * scale**2) - scale.log() - math.log(math.sqrt(2 * math.pi))
        return normal.sum(-1) - prepared["jacobian"]

    def log_prob_fn(self, action: torch.Tensor) -> Callable[[torch.Tensor, torch.Tensor | None], torch.Tensor]:
        """``f(observation, index) -> log π(action[index] | observation)``, differentiable in the parameters."""
        prepared = self.prepare_log_prob(action)

        def log_prob(obs: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
            rows = prepared if idx is None else {k: v[idx] for k, v in prepared.items()}
            return self.log_prob(obs, rows)

        return log_prob


# ----------------------------------------------------------------------------------------------------------------
# Lean collection for gymnasium envs
# ----------------------------------------------------------------------------------------------------------------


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
        self.frames = 0
        self._episodes_started = 0
        self._episode_seeds = [0] * num_envs
        self._actions: list[list[np.ndarray]] = [[] for _ in range(num_envs)]
        self._ep_return = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)
        self._obs = np.stack([self._reset(i) for i in range(num_envs)])

    # ------------------------------------------------------------------ episodes
    def _reset(self, i: int) -> np.ndarray:
        seed = _episode_seed(self.seed, self._episodes_started)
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
            action, p = actor.sample(self._normalise(cur) if self.obs_norm is not None else cur)
            actions.append(action)
            params.append(p)
            act_np = action.numpy()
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
        return TensorDict(root, batch_size=[n, t_max])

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


# ----------------------------------------------------------------------------------------------------------------
# Update steps
# ----------------------------------------------------------------------------------------------------------------


class NonFiniteGuard:
    """Skips optimiser steps on a non-finite loss, counts them, and raises after ``max_consecutive`` in a row.

    A skipped step leaves the parameters (and the optimiser state) unchanged.
    """

    def __init__(self, what: str, max_consecutive: int = 3) -> None:
        self.what = what
        self.max_consecutive = int(max_consecutive)
        self.consecutive = 0
        self.skipped = 0

    def ok(self, loss: torch.Tensor) -> bool:
        if bool(torch.isfinite(loss)):
            self.consecutive = 0
            return True
        self.consecutive += 1
        self.skipped += 1
        logger.warning(
            "%s: non-finite loss (%s); step skipped (%d in a row).", self.what, float(loss), self.consecutive
        )
        if self.consecutive >= self.max_consecutive:
            raise FloatingPointError(
                f"{self.what}: {self.consecutive} non-finite losses in a row; check the demos and the agent batch for "
                "NaN/inf inputs (validate_demos), or lower the learning rate."
            )
        return False

    def state_dict(self) -> dict[str, int]:
        return {"consecutive": self.consecutive, "skipped": self.skipped}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.consecutive, self.skipped = int(state["consecutive"]), int(state["skipped"])


def _mean(values: list[torch.Tensor | float]) -> float:
    return float(torch.stack([torch.as_tensor(v, dtype=torch.float32) for v in values]).mean()) if values else math.nan


class DiscriminatorUpdate:
    """``num_updates`` optimiser steps of a discriminator loss on uniform samples of expert and agent data.

    The loss draws the samples itself (its ``expert_batch_size`` / ``agent_batch_size`` and ``generator``):
    every call sees ``TensorDict(expert=<all demos>, agent=<the whole batch>)``.

    Args:
        loss: a :class:`~torchrl_irl.objectives.GAILDiscriminatorLoss` or
            :class:`~torchrl_irl.objectives.AIRLDiscriminatorLoss`.
        optimizer: over ``loss.parameters()``.

    Keyword Args:
        num_updates: optimiser steps per batch.
        max_grad_norm: clip the gradient norm (``None``: no clipping).
    """

    def __init__(
        self,
        loss: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        *,
        num_updates: int,
        max_grad_norm: float | None = None,
    ) -> None:
        if num_updates < 0:
            raise ValueError(f"num_discriminator_updates: expected >= 0, got {num_updates}.")
        self.loss = loss
        self.optimizer = optimizer
        self.num_updates = int(num_updates)
        self.max_grad_norm = max_grad_norm
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("discriminator")

    def __call__(self, expert: TensorDictBase, agent: TensorDictBase) -> dict[str, float]:
        data = TensorDict(expert=expert, agent=agent)
        logs: dict[str, list] = defaultdict(list)
        for _ in range(self.num_updates):
            out = self.loss(data)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            if not self.guard.ok(total):
                continue
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
            self.optimizer.step()
            for k, v in out.items():
                logs[k].append(v.detach())
        metrics = {f"discriminator/{k}": _mean(v) for k, v in logs.items()}
        metrics["discriminator/skipped_steps"] = float(self.guard.skipped)
        return metrics

    def state_dict(self) -> dict[str, int]:
        return self.guard.state_dict()

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.guard.load_state_dict(state)


_PPO_DIAGNOSTICS = ("loss_objective", "loss_critic", "kl_approx", "clip_fraction")


class PPOUpdate:
    """Epochs of minibatch SGD on TorchRL's :class:`~torchrl.objectives.ClipPPOLoss`.

    Each epoch draws a permutation of the flattened batch (``generator``) and splits it into minibatches; each
    minibatch takes one step on ``loss_objective + loss_critic (+ loss_entropy)`` with the gradient norm clipped
    to ``max_grad_norm``.

    With ``fast=True`` (and a loss configuration it covers: ``entropy_bonus=False``, no value clipping, no delayed
    actor, no advantage normaliser, ``reduction="mean"``, a :class:`TensorActor`-shaped actor) each minibatch is
    computed on plain tensors -- the same formula as ``ClipPPOLoss.forward``, with the actor's own distribution
    class, unbiased-std advantage standardisation clamped at float32 resolution, ``log``-ratio clipping at
    ``loss._clip_bounds``, ``critic_coeff · distance_loss`` -- so that per-minibatch TensorDict work disappears.
    ``tests/trainers/test_adversarial.py`` checks that both paths give the same parameters. Otherwise, or with
    ``fast=False``, ``loss(minibatch)`` is called on TensorDict minibatches.

    Args:
        loss: the ClipPPOLoss (its actor and critic are the trained modules).
        optimizer: over ``loss.parameters()``.

    Keyword Args:
        num_epochs: passes over the batch.
        minibatch_size: transitions per step (the last minibatch of an epoch may be smaller).
        max_grad_norm: gradient-norm clip (``None``: none).
        generator: random source of the permutations (checkpoint it).
        fast: use the tensor-level path when the configuration allows it.
        compile: ``torch.compile`` the fast path's minibatch loss (pays a one-off compilation, tens of seconds on a
            laptop CPU; ``benchmarks/throughput.py --compile`` measures whether it pays back).
    """

    def __init__(
        self,
        loss: ClipPPOLoss,
        optimizer: torch.optim.Optimizer,
        *,
        num_epochs: int,
        minibatch_size: int,
        max_grad_norm: float | None = 0.5,
        generator: torch.Generator | None = None,
        fast: bool = True,
        compile: bool = False,
    ) -> None:
        if num_epochs < 1 or minibatch_size < 1:
            raise ValueError(f"ppo_epochs and minibatch_size must be >= 1, got {num_epochs}, {minibatch_size}.")
        self.loss = loss
        self.optimizer = optimizer
        self.num_epochs = int(num_epochs)
        self.minibatch_size = int(minibatch_size)
        self.max_grad_norm = max_grad_norm
        self.generator = generator
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("PPO")
        self.fast_reason = self._fast_unsupported() if fast else "fast=False"
        self.fast = self.fast_reason is None
        if fast and not self.fast:
            logger.info(
                "PPOUpdate: tensor fast path off (%s); using ClipPPOLoss on TensorDict minibatches.", self.fast_reason
            )
        if self.fast:
            self.actor = TensorActor(loss.actor_network)
            critic = loss.critic_network
            self.critic_net, self.critic_in_key = critic.module, critic.in_keys[0]
            self._minibatch_loss = self._minibatch_loss_eager
            if compile:
                # Inductor fuses the minibatch's small ops (forward and backward). The last minibatch of an epoch
                # may be smaller: dynamic=False compiles that shape once more.
                self._minibatch_loss = torch.compile(self._minibatch_loss_eager, dynamic=False)
        elif compile:
            logger.warning(
                "PPOUpdate: compile=True needs the tensor fast path (%s); running eagerly.", self.fast_reason
            )

    def _fast_unsupported(self) -> str | None:
        loss = self.loss
        if type(loss) is not ClipPPOLoss:
            return f"{type(loss).__name__} is not ClipPPOLoss"
        checks = {
            "entropy_bonus=True": loss.entropy_bonus,
            "clip_value set": loss.clip_value,
            "delay_actor=True": loss.delay_actor,
            "advantage_norm set": loss.advantage_norm is not None,
            "normalize_advantage_exclude_dims set": bool(loss.normalize_advantage_exclude_dims),
            "reduction != 'mean'": loss.reduction != "mean",
            "max_importance_ratio set": loss.max_importance_ratio is not None,
            "asymmetric clip": getattr(loss, "_asymmetric_clip", False),
            "no critic": not loss._has_critic,
        }
        for reason, bad in checks.items():
            if bad:
                return reason
        try:
            TensorActor(loss.actor_network)
        except TypeError as err:
            return str(err)
        critic = loss.critic_network
        if not isinstance(critic, TensorDictModule) or len(critic.in_keys) != 1:
            return "critic is not a one-input TensorDictModule"
        if list(critic.out_keys) != [loss.tensor_keys.value]:
            return "critic writes other keys than the loss's value key"
        return None

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        keys = self.loss.tensor_keys
        flat = batch.reshape(-1)
        n = flat.batch_size[0]
        logs: dict[str, list] = defaultdict(list)
        if self.fast:
            data = self._fast_data(flat)
            self._clip_bounds = self.loss._clip_bounds  # read once per batch (two log1p per read)
        else:
            needed = list(
                dict.fromkeys(
                    [
                        *self.loss.actor_network.in_keys,
                        *self.loss.critic_network.in_keys,
                        keys.action,
                        keys.sample_log_prob,
                        keys.advantage,
                        keys.value_target,
                    ]
                )
            )
            data = flat.select(*needed)
        for _ in range(self.num_epochs):
            perm = torch.randperm(n, generator=self.generator)
            if self.fast:
                # One gather per epoch; the minibatches are then contiguous slices (the same rows as perm.split).
                shuffled = {k: v[perm] for k, v in data.items()}
            for start, idx in zip(range(0, n, self.minibatch_size), perm.split(self.minibatch_size), strict=True):
                if self.fast:
                    mb = {k: v[start : start + self.minibatch_size] for k, v in shuffled.items()}
                    total, diag = self._minibatch_loss(mb, *self._clip_bounds, self.loss.critic_coeff)
                else:
                    out = self.loss(data[idx])
                    total = sum(v for k, v in out.items() if k.startswith("loss_"))
                    diag = [out[k] for k in _PPO_DIAGNOSTICS]
                if not self.guard.ok(total):
                    continue
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                if self.max_grad_norm is not None:
                    logs["grad_norm"].append(self._clip_grad_norm())
                self.optimizer.step()
                logs["diag"].append(torch.stack([d.detach() for d in diag]) if not self.fast else diag)
        out = dict(
            zip((f"policy/{k}" for k in _PPO_DIAGNOSTICS), torch.stack(logs["diag"]).mean(0).tolist(), strict=True)
        )
        if logs["grad_norm"]:
            out["policy/grad_norm"] = float(torch.stack(logs["grad_norm"]).mean())
        out["policy/skipped_steps"] = float(self.guard.skipped)
        out["policy/kl"] = out.pop("policy/kl_approx")
        with torch.no_grad():
            dist = self.loss.actor_network.get_dist(flat.select(*self.loss.actor_network.in_keys))
            out["policy/entropy"] = float(analytic_entropy(dist).mean())
        return out

    def state_dict(self) -> dict[str, int]:
        return self.guard.state_dict()

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.guard.load_state_dict(state)

    def _clip_grad_norm(self) -> torch.Tensor:
        # torch.nn.utils.clip_grad_norm_ (foreach norm, coefficient max_norm / (norm + 1e-6) clamped at 1), without
        # its per-call grouping of tensors by device and dtype: the parameters are one CPU float32 group.
        grads = [p.grad for p in self.params if p.grad is not None]
        norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
        coef = (self.max_grad_norm / (norm + 1e-6)).clamp(max=1.0)
        torch._foreach_mul_(grads, coef)
        return norm

    def _fast_data(self, flat: TensorDictBase) -> dict[str, torch.Tensor]:
        keys = self.loss.tensor_keys
        advantage = flat.get(keys.advantage)
        data = {
            "actor_in": flat.get(self.actor.in_key),
            "critic_in": flat.get(self.critic_in_key),
            "log_prob": flat.get(keys.sample_log_prob).reshape(advantage.shape[:-1]),
            "advantage": advantage,
            "value_target": flat.get(keys.value_target),
        }
        prepared = self.actor.prepare_log_prob(flat.get(keys.action))
        data.update({f"lp_{k}": v for k, v in prepared.items()})
        return data

    def _minibatch_loss_eager(
        self, mb: dict[str, torch.Tensor], clip_low: torch.Tensor, clip_high: torch.Tensor, critic_coeff: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # ClipPPOLoss.forward (torchrl 0.15) for the configuration _fast_unsupported admits, on plain tensors.
        from torchrl.objectives.utils import distance_loss

        advantage = mb["advantage"]
        if self.loss.normalize_advantage and advantage.numel() > 1:
            eps = torch.finfo(torch.float).resolution
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(eps)
        prepared = {k[3:]: v for k, v in mb.items() if k.startswith("lp_")}
        log_prob = self.actor.log_prob(mb["actor_in"], prepared)
        log_weight = (log_prob - mb["log_prob"]).unsqueeze(-1)
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(clip_low, clip_high)
        gain2 = log_weight_clip.exp() * advantage
        loss_objective = -torch.minimum(gain1, gain2).mean()
        value = self.critic_net(mb["critic_in"])
        loss_critic = (critic_coeff * distance_loss(mb["value_target"], value, self.loss.loss_critic_type)).mean()
        with torch.no_grad():  # _PPO_DIAGNOSTICS, in order, as one tensor
            diag = torch.stack(
                [
                    loss_objective,
                    loss_critic,
                    (-log_weight).mean(),
                    (log_weight_clip != log_weight).float().mean(),
                ]
            )
        return loss_objective + loss_critic, diag


class TRPOUpdate:
    """One :meth:`TRPOLoss.policy_step` (natural-gradient step under a KL bound) and a separate value fit.

    Args:
        loss: the :class:`~torchrl_irl.objectives.trpo.TRPOLoss`.
        critic_optimizer: over the critic's parameters only.

    Keyword Args:
        critic_epochs: passes of minibatch regression on ``loss_critic`` after the policy step.
        critic_minibatch_size: transitions per value step.
        generator: random source of the permutations (checkpoint it).
    """

    def __init__(
        self,
        loss: TRPOLoss,
        critic_optimizer: torch.optim.Optimizer,
        *,
        critic_epochs: int,
        critic_minibatch_size: int,
        generator: torch.Generator | None = None,
    ) -> None:
        self.loss = loss
        self.critic_optimizer = critic_optimizer
        self.critic_epochs = int(critic_epochs)
        self.critic_minibatch_size = int(critic_minibatch_size)
        self.generator = generator
        self.rejected_steps = 0

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        info = self.loss.policy_step(batch)
        self.rejected_steps += int(not bool(info["step_accepted"]))
        keys = self.loss.tensor_keys
        flat = batch.reshape(-1)
        data = flat.select(*self.loss.critic_network.in_keys, keys.value_target)
        n = flat.batch_size[0]
        critic_losses = []
        for _ in range(self.critic_epochs):
            for idx in torch.randperm(n, generator=self.generator).split(self.critic_minibatch_size):
                value_loss = self.loss.loss_critic(data[idx])
                self.critic_optimizer.zero_grad(set_to_none=True)
                value_loss.backward()
                self.critic_optimizer.step()
                critic_losses.append(value_loss.detach())
        return {
            "policy/kl": float(info["kl"]),
            "policy/entropy": float(info["entropy"]),
            "policy/loss_critic": _mean(critic_losses),
            "policy/step_fraction": float(info["step_fraction"]),
            "policy/line_search_iterations": float(info["line_search_iterations"]),
            "policy/rejected_steps": float(self.rejected_steps),
        }

    def state_dict(self) -> dict[str, int]:
        return {"rejected_steps": self.rejected_steps}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.rejected_steps = int(state["rejected_steps"])


# ----------------------------------------------------------------------------------------------------------------
# The loop
# ----------------------------------------------------------------------------------------------------------------


def check_fixed_horizon(terminated: torch.Tensor, *, where: str, allow_variable_horizon: bool) -> bool:
    """Whether ``terminated`` holds a termination; raise if it does and variable horizons are not allowed.

    Raises:
        ValueError: on a termination with ``allow_variable_horizon=False`` (the survival-bias explanation).
    """
    has = bool(terminated.any())
    if has and not allow_variable_horizon:
        raise ValueError(
            f"{where} holds terminated episodes: this env has a variable horizon. The sign of a learned reward "
            "then acts as a survival incentive the expert never showed (GAIL's -log(1-D) > 0 pays for staying "
            "alive, log D < 0 for dying early, a 'standard' running normalisation switches between them). Set "
            "allow_variable_horizon=true and price the steps after a termination with an absorbing state "
            "(LearnedReward(absorbing=AbsorbingState(horizon)); the recipes' absorbing_state=true does it)."
        )
    return has


@dataclass
class AdversarialState:
    """Counters of an adversarial run (checkpointed)."""

    frames: int = 0
    batches: int = 0
    wall_time_s: float = 0.0
    eval_curve: list = field(default_factory=list)
    stage_seconds: dict = field(default_factory=dict)
    stage_cpu_seconds: dict = field(default_factory=dict)
    saw_termination: bool = False

    def state_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "batches": self.batches,
            "wall_time_s": self.wall_time_s,
            "eval_curve": [list(map(float, row)) for row in self.eval_curve],
            "stage_seconds": dict(self.stage_seconds),
            "stage_cpu_seconds": dict(self.stage_cpu_seconds),
            "saw_termination": self.saw_termination,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.frames = int(state["frames"])
        self.batches = int(state["batches"])
        self.wall_time_s = float(state["wall_time_s"])
        self.eval_curve = [list(row) for row in state["eval_curve"]]
        self.stage_seconds = dict(state["stage_seconds"])
        self.stage_cpu_seconds = dict(state.get("stage_cpu_seconds", {}))
        self.saw_termination = bool(state["saw_termination"])


class AdversarialTrainer:
    """GAIL / AIRL training: collect → discriminator → relabel → GAE → policy, with logs, evals and checkpoints.

    Args:
        collector: yields TED batches from the current policy (:class:`GymVectorCollector` or a TorchRL
            ``Collector``); iterated until exhausted.

    Keyword Args:
        expert_demos: the expert transitions, carrying the same observation keys as the agent's batches
            (``ObsNormStats.apply``: the same statistics). Their env reward, if present, is dropped here.
        discriminator_update: :class:`DiscriminatorUpdate`.
        reward_transform: :class:`~torchrl_irl.rewards.transform.LearnedReward` applied to each whole batch after
            the discriminator updates.
        value_estimator: e.g. ``torchrl.objectives.value.GAE``, run under ``no_grad`` on the relabelled batch.
        policy_update: :class:`PPOUpdate` or :class:`TRPOUpdate`.
        state: counters (:class:`AdversarialState`), restored by the caller's checkpointer on resume.
        allow_variable_horizon: accept terminations (see the module note); default ``False`` raises on the first.
        eval_fn: ``() -> dict`` of evaluation metrics (deterministic policy, env reward), called every
            ``eval_interval`` frames and after the last batch; its ``"eval/return"`` (and optional
            ``"eval/normalized_score"``) go into ``state.eval_curve``.
        eval_interval: frames between evaluations (``None``: only at the end).
        log_fn: ``(metrics, step) -> None`` called once per batch (TensorBoard).
        checkpoint_fn: ``(frames) -> None`` called after every batch (a ``RunCheckpointer.save``, which applies its
            own interval).
        progress: show a tqdm bar.
        total_frames: for the progress bar.
        on_batch: optional ``(batch, metrics) -> None`` hook, after the policy update (tests, extra logging).
    """

    def __init__(
        self,
        collector: Iterable[TensorDictBase],
        *,
        expert_demos: TensorDictBase,
        discriminator_update: DiscriminatorUpdate,
        reward_transform: LearnedReward,
        value_estimator: Callable[[TensorDictBase], TensorDictBase],
        policy_update: PPOUpdate | TRPOUpdate,
        state: AdversarialState | None = None,
        allow_variable_horizon: bool = False,
        eval_fn: Callable[[], dict[str, float]] | None = None,
        eval_interval: int | None = None,
        log_fn: Callable[[dict[str, float], int], None] | None = None,
        checkpoint_fn: Callable[[int], None] | None = None,
        progress: bool = True,
        total_frames: int | None = None,
        on_batch: Callable[[TensorDictBase, dict[str, float]], None] | None = None,
    ) -> None:
        if ("next", "reward") in expert_demos.keys(True):
            # The expert's env reward is never an input of IRL training: remove it so no later step can read it.
            expert_demos = expert_demos.exclude(("next", "reward"))
        self.collector = collector
        self.expert_demos = expert_demos
        self.discriminator_update = discriminator_update
        self.reward_transform = reward_transform
        self.value_estimator = value_estimator
        self.policy_update = policy_update
        self.state = state if state is not None else AdversarialState()
        self.allow_variable_horizon = bool(allow_variable_horizon)
        self.eval_fn = eval_fn
        self.eval_interval = eval_interval
        self.log_fn = log_fn
        self.checkpoint_fn = checkpoint_fn
        self.progress = progress
        self.total_frames = total_frames
        self.on_batch = on_batch
        self.timer = StageTimer()
        if ("next", "terminated") in expert_demos.keys(True):
            if check_fixed_horizon(
                expert_demos.get(("next", "terminated")),
                where="the expert demos",
                allow_variable_horizon=self.allow_variable_horizon,
            ):
                self.state.saw_termination = True

    def _evaluate(self, metrics: dict[str, float]) -> None:
        if self.eval_fn is None:
            return
        # Evaluation never perturbs training randomness: a run evaluated more or less often (or resumed, with
        # an extra evaluation at the stop) draws the same actions.
        with self.timer("eval"), torch.random.fork_rng(devices=[]):
            res = self.eval_fn()
        metrics.update(res)
        self.state.eval_curve.append(
            [self.state.frames, res.get("eval/return", math.nan), res.get("eval/normalized_score", math.nan)]
        )

    def train(self) -> AdversarialState:
        """Run the loop until the collector is exhausted; return the state (also updated in place)."""
        st, timer = self.state, self.timer
        pbar = tqdm(total=self.total_frames, initial=st.frames, desc="adversarial", disable=not self.progress)
        next_eval = None
        if self.eval_interval:
            next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval
        evaluated_at = None
        base_wall, base_cpu = dict(st.stage_seconds), dict(st.stage_cpu_seconds)  # restored on resume
        timer.reset()
        t_start = time.perf_counter() - st.wall_time_s
        iterator = iter(self.collector)
        absorbing = getattr(self.reward_transform, "absorbing", None)
        while True:
            t_iter = time.perf_counter()
            with timer("collect"):
                batch = next(iterator, None)
            if batch is None:
                break
            n = batch.numel()
            st.frames += n
            st.batches += 1
            metrics: dict[str, float] = {}
            if check_fixed_horizon(
                batch.get(("next", "terminated")),
                where=f"agent batch {st.batches}",
                allow_variable_horizon=self.allow_variable_horizon,
            ):
                st.saw_termination = True
            with timer("discriminator"):
                if absorbing is not None:  # the absorbing state's occupancy counts: once per batch
                    absorbing.observe_agent(batch)
                    metrics.update(absorbing.metrics())
                metrics.update(self.discriminator_update(self.expert_demos, batch))
            with timer("relabel"):
                batch = self.reward_transform(batch)
            with timer("gae"), torch.no_grad():
                batch = self.value_estimator(batch)
            with timer("policy"):
                metrics.update(self.policy_update(batch))
            t_work = time.perf_counter() - t_iter
            metrics.update(self._batch_metrics(batch))
            metrics["perf/env_steps_per_s"] = n / max(t_work, 1e-9)
            metrics["perf/env_steps_per_cpu_s"] = n / max(sum(timer.last_cpu.get(k, 0.0) for k in STAGES[:5]), 1e-9)
            for name in STAGES[:5]:
                metrics[f"perf/{name}_s"] = timer.last.get(name, 0.0)
            if next_eval is not None and st.frames >= next_eval:
                next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval
                self._evaluate(metrics)
                evaluated_at = st.frames
            if self.on_batch is not None:
                self.on_batch(batch, metrics)
            with timer("log_checkpoint"):
                if self.log_fn is not None:
                    self.log_fn(metrics, st.frames)
                st.stage_seconds = {k: base_wall.get(k, 0.0) + timer.totals.get(k, 0.0) for k in STAGES}
                st.stage_cpu_seconds = {k: base_cpu.get(k, 0.0) + timer.cpu_totals.get(k, 0.0) for k in STAGES}
                st.wall_time_s = time.perf_counter() - t_start
                if self.checkpoint_fn is not None:
                    self.checkpoint_fn(st.frames)
            pbar.update(n)
            post = {"D_acc_e": metrics.get("discriminator/expert_accuracy"), "ret": metrics.get("train/episode_return")}
            if "eval/normalized_score" in metrics:
                post["score"] = metrics["eval/normalized_score"]
            pbar.set_postfix({k: f"{v:.2f}" for k, v in post.items() if v is not None})
        if self.eval_fn is not None and evaluated_at != st.frames and st.frames > 0:
            metrics = {}
            self._evaluate(metrics)
            if self.log_fn is not None:
                self.log_fn(metrics, st.frames)
            st.stage_seconds["eval"] = base_wall.get("eval", 0.0) + timer.totals.get("eval", 0.0)
            st.stage_cpu_seconds["eval"] = base_cpu.get("eval", 0.0) + timer.cpu_totals.get("eval", 0.0)
        st.wall_time_s = time.perf_counter() - t_start
        pbar.close()
        return st

    def _batch_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        rt = self.reward_transform
        out = {"reward/learned_mean": float(batch.get(rt.reward_key).mean())}
        if rt.normalize != "none":
            out["reward/raw_running_mean"] = float(rt.reward_mean)
            out["reward/raw_running_std"] = float(rt.reward_var.sqrt())
        env_reward = batch.get(rt.env_reward_key, None)
        if env_reward is not None:
            out["train/env_reward_mean"] = float(env_reward.float().mean())
        done = batch.get(("next", "done")).squeeze(-1)
        ep_reward = batch.get(("next", "episode_reward"), None)
        if ep_reward is not None and done.any():
            out["train/episode_return"] = float(ep_reward.squeeze(-1)[done].mean())
            out["train/episodes"] = float(done.sum())
        return out


# ----------------------------------------------------------------------------------------------------------------
# Builders shared by the GAIL and AIRL recipes
# ----------------------------------------------------------------------------------------------------------------


def build_policy_update(
    kind: str,
    actor: ProbabilisticTensorDictSequential,
    critic: TensorDictModule,
    cfg: Any,
    *,
    generator: torch.Generator,
) -> tuple[PPOUpdate | TRPOUpdate, dict[str, Any]]:
    """The policy optimiser named by ``kind`` (``"ppo"`` or ``"trpo"``) and its checkpoint components.

    ``cfg`` provides the recipe fields: PPO -- ``clip_epsilon``, ``critic_coeff``, ``loss_critic_type``,
    ``normalize_advantage``, ``lr``, ``ppo_epochs``, ``minibatch_size``, ``max_grad_norm``, ``ppo_fast_path``;
    TRPO -- ``max_kl``, ``damping``, ``cg_iters``, ``backtrack_iters``, ``backtrack_coeff``,
    ``normalize_advantage``, ``loss_critic_type``, ``critic_lr``, ``critic_epochs``, ``critic_minibatch_size``.

    Raises:
        ValueError: for another ``kind``.
    """
    if kind == "ppo":
        loss = ClipPPOLoss(
            actor,
            critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=False,
            critic_coeff=cfg.critic_coeff,
            loss_critic_type=cfg.loss_critic_type,
            normalize_advantage=cfg.normalize_advantage,
        )
        # fused: one kernel for all parameters (the same Adam update, far less per-step overhead on CPU).
        optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.lr, fused=True)
        update = PPOUpdate(
            loss,
            optimizer,
            num_epochs=cfg.ppo_epochs,
            minibatch_size=cfg.minibatch_size,
            max_grad_norm=cfg.max_grad_norm,
            generator=generator,
            fast=cfg.ppo_fast_path,
            compile=cfg.get("ppo_compile", False),
        )
        return update, {"policy_loss": loss, "policy_optim": optimizer, "ppo": update}
    if kind == "trpo":
        loss = TRPOLoss(
            actor,
            critic,
            max_kl=cfg.max_kl,
            damping=cfg.damping,
            cg_iters=cfg.cg_iters,
            backtrack_iters=cfg.backtrack_iters,
            backtrack_coeff=cfg.backtrack_coeff,
            normalize_advantage=cfg.normalize_advantage,
            loss_critic_type=cfg.loss_critic_type,
        )
        optimizer = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr)
        update = TRPOUpdate(
            loss,
            optimizer,
            critic_epochs=cfg.critic_epochs,
            critic_minibatch_size=cfg.critic_minibatch_size,
            generator=generator,
        )
        return update, {"policy_loss": loss, "critic_optim": optimizer, "trpo": update}
    raise ValueError(f"policy_optimizer: expected 'ppo' or 'trpo', got {kind!r}.")


def build_collector(
    kind: str,
    env_id: str,
    actor: ProbabilisticTensorDictSequential,
    *,
    obs_norm: ObsNormStats | None,
    num_envs: int,
    frames_per_batch: int,
    total_frames: int,
    seed: int,
) -> GymVectorCollector | Any:
    """``kind="lean"``: a :class:`GymVectorCollector` (gymnasium ids; exact resume); ``"torchrl"``: TorchRL's
    ``Collector`` over ``make_env`` (a ``SerialEnv`` when ``num_envs > 1``; any env id, resume restarts episodes).

    ``total_frames`` is the run's total for ``"lean"`` (the collector checkpoints its own frame count) and the
    frames still to collect for ``"torchrl"``.
    """
    from torchrl_irl.envs import make_env, parse_env_id

    if kind == "lean":
        if parse_env_id(env_id)[0] != "gym":
            raise ValueError(f"collector='lean' steps gymnasium envs only; use collector=torchrl for {env_id!r}.")
        return GymVectorCollector(
            env_id,
            actor,
            num_envs=num_envs,
            frames_per_batch=frames_per_batch,
            total_frames=total_frames,
            obs_norm=obs_norm,
            seed=seed,
        )
    if kind == "torchrl":
        from tensordict.nn import InteractionType
        from torchrl.collectors import Collector
        from torchrl.envs import SerialEnv

        if num_envs == 1:
            env = make_env(env_id, seed=seed, obs_norm=obs_norm)
        else:
            env = SerialEnv(num_envs, lambda: make_env(env_id, obs_norm=obs_norm))
            env.set_seed(seed)
        return Collector(
            env,
            actor,
            frames_per_batch=frames_per_batch,
            total_frames=total_frames,
            exploration_type=InteractionType.RANDOM,
            auto_register_policy_transforms=False,
        )
    raise ValueError(f"collector: expected 'lean' or 'torchrl', got {kind!r}.")
