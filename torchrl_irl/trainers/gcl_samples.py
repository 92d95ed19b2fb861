r"""``D_samp`` of Guided Cost Learning and the trajectory log-densities its importance weights need.

Finn, Levine & Abbeel (2016), arXiv:1603.00448, Algorithms 1-2. :class:`SampleBank` keeps every sampled
trajectory (by its real steps, :class:`~torchrl_irl.data.trajectories.PackedTrajectories`: a TorchRL replay buffer
that grows, never overwrites) with its log-density under every past sampling policy and the demos', and draws the
background batches of :class:`~torchrl_irl.objectives.gcl.GCLCostLoss` with the mixture ``log q`` of each;
:func:`trajectory_log_prob` is ``log q(τ) = Σ_t log π(u_t|x_t)`` of whole trajectories (the layout of
:mod:`torchrl_irl.data.trajectories`) under a policy.
"""

from __future__ import annotations

import copy
import logging
import math
from typing import Any, Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from tensordict.utils import NestedKey
from torchrl.data import TensorDictReplayBuffer

from torchrl_irl.data.trajectories import ABSORBING_KEY, MASK_KEY, PackedTrajectories, TrajectoryInfo
from torchrl_irl.devices import module_device, to_device
from torchrl_irl.modules import TensorActor, clamp_to_bounds

logger = logging.getLogger(__name__)

__all__ = ["SampleBank", "trajectory_log_prob"]


# ----------------------------------------------------------------------------------------------------------------
# Log-densities of trajectories under a policy
# ----------------------------------------------------------------------------------------------------------------


class _PolicyEvaluator:
    """``log π(u|x)`` of a make_actor-style policy on plain tensors (TensorActor), tanh-bound actions clamped."""

    def __init__(self, actor: ProbabilisticTensorDictSequential, action_bound_eps: float) -> None:
        self.actor = actor
        self.tensor_actor = TensorActor(actor)
        self.action_bound_eps = float(action_bound_eps)

    @torch.no_grad()
    def step_log_prob(self, observation: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        device = module_device(self.actor)  # trajectories stored on the CPU, the policy on the learner's device
        observation, action = to_device(observation, device), to_device(action, device)
        dist = self.tensor_actor.dist(observation)
        action, clamped = clamp_to_bounds(dist, action, observation.shape[:1], self.action_bound_eps)
        return dist.log_prob(action).reshape(observation.shape[0]).to(torch.float64), clamped


def trajectory_log_prob(
    actor: ProbabilisticTensorDictSequential,
    trajectories: TensorDictBase,
    *,
    observation_key: NestedKey | None = None,
    action_key: NestedKey = "action",
    action_bound_eps: float = 1e-6,
    chunk_size: int = 262_144,
) -> torch.Tensor:
    """``log q(τ) = Σ_t log π(u_t|x_t)`` of each trajectory ``[n, H]`` under ``actor``, float64 ``[n]``.

    Sums over the real steps (``mask`` and not ``absorbing``). Actions within ``action_bound_eps`` (relative) of a
    tanh bound are clamped first, as :func:`~torchrl_irl.modules.policy_log_prob` does, so the result is
    finite. ``actor`` must have the :class:`~torchrl_irl.modules.TensorActor` structure
    (:func:`~torchrl_irl.networks.make_actor`).
    """
    return _trajectory_log_prob(
        _PolicyEvaluator(actor, action_bound_eps), trajectories, observation_key, action_key, chunk_size
    )[0]


def _trajectory_log_prob(
    evaluator: _PolicyEvaluator,
    trajectories: TensorDictBase,
    observation_key: NestedKey | None,
    action_key: NestedKey,
    chunk_size: int,
) -> tuple[torch.Tensor, int]:
    n, h = trajectories.shape
    if n == 0:
        return torch.zeros(0, dtype=torch.float64), 0
    obs_key = observation_key if observation_key is not None else evaluator.tensor_actor.in_key
    obs = trajectories.get(obs_key).reshape(n * h, -1)
    action = trajectories.get(action_key)
    action = action.reshape(n * h, *action.shape[2:]) if action.ndim > 2 else action.reshape(n * h)
    real = trajectories.get(MASK_KEY).reshape(n * h).bool()
    absorbing = trajectories.get(ABSORBING_KEY, None)
    if absorbing is not None:
        real = real & ~absorbing.reshape(n * h).bool()
    rows = real.nonzero().squeeze(-1)
    return _steps_log_prob(evaluator, obs[rows], action[rows], rows.cpu() // h, n, chunk_size)


def _steps_log_prob(
    evaluator: _PolicyEvaluator,
    obs: torch.Tensor,
    action: torch.Tensor,
    owner: torch.Tensor,
    n: int,
    chunk_size: int,
) -> tuple[torch.Tensor, int]:
    """``Σ_t log π(u_t|x_t)`` per trajectory of real steps ``[T]`` (``owner``: each step's trajectory in ``[0, n)``;
    the padded and the packed layouts reach the same sums, in the same order)."""
    total = torch.zeros(n, dtype=torch.float64)  # the bank's bookkeeping (log q tables) stays on the CPU
    clamped = 0
    for rows in torch.arange(owner.numel()).split(chunk_size):
        lp, cl = evaluator.step_log_prob(obs[rows], action[rows])
        total.index_add_(0, owner[rows], lp.cpu())
        clamped += int(cl.sum())
    return total, clamped


# ----------------------------------------------------------------------------------------------------------------
# D_samp
# ----------------------------------------------------------------------------------------------------------------


def _plain_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


class SampleBank:
    r"""``D_samp`` of Guided Cost Learning: all past sampled trajectories, and their mixture ``log q``.

    Finn, Levine & Abbeel (2016), arXiv:1603.00448, Algorithm 1 (line 4: ``D_samp ← D_samp ∪ D_traj``) and
    Algorithm 2 (a background batch drawn from ``D_samp``, the demo batch appended). Trajectories are stored
    in a TorchRL :class:`~torchrl.data.TensorDictReplayBuffer` over a
    :class:`~torchrl.data.LazyTensorStorage` (``[capacity, H]``), which is grown, never overwritten: every past
    sample is kept.

    Importance weights need ``log q`` of each background trajectory under the distribution the background batch
    was drawn from. A batch of ``b_s`` uniform draws from ``D_samp`` and ``b_d`` demos (``B = b_s + b_d``) is a
    stratified sample of::

        z(τ) = (b_d/B)·d̂(τ) + (b_s/B)·Σ_κ (n_κ/N)·q_κ(τ)      (proposal="mixture", demo_density given)

    where ``q_κ`` are the sampling policies so far (``n_κ`` of the ``N`` stored trajectories came from
    ``q_κ``) and ``d̂`` a rough density of the demonstrations (the expert's own is unknown; the recipe fits a
    behavioural-cloning policy, the "documented approximation"). This is the balance-heuristic multiple
    importance sampling density, and it is evaluated *exactly*: each stored trajectory and each demonstration
    is scored under every past policy (snapshots are kept), incrementally -- each new policy scores the stored
    trajectories and the demos once, each new trajectory is scored under the past policies once.

    Only the real steps of a trajectory are stored (:class:`~torchrl_irl.data.trajectories.PackedTrajectories`;
    :meth:`trajectories` gives them back padded to ``H``), so memory, checkpoints and the scoring of stored
    samples under a new policy grow with the transitions collected: a policy that falls after 20 of 1000 steps
    stores 20 rows, not 1000.

    Variants:

    * ``demo_density=None``: the demos are scored under the sampler mixture alone (``z = Σ_κ (n_κ/N) q_κ``
      for demos and samples), i.e. treated as if drawn from the sampling policies;
    * ``proposal="own"``: each sample is weighted by the density of the process that sampled it (the
      log-probabilities recorded at collection time), demos by ``d̂`` (or the sampler mixture without it). Also
      unbiased for ``Z``, with a higher variance; nothing is re-scored.

    A trajectory that spans a batch boundary was sampled partly by the previous policy: in the mixture it is
    counted as a sample of the policy that finished it (an approximation; none occur when
    ``frames_per_batch = num_envs·H`` without terminations, and ``spanning_fraction`` reports them).

    Args:
        actor: the sampling policy (trained in place by the RL step; :class:`TensorActor` structure).
        demo_trajectories: the demonstrations ``[N_demo, H]`` (:func:`episodes_to_trajectories`).

    Keyword Args:
        proposal: ``"mixture"`` (default) or ``"own"``.
        demo_density: a probabilistic actor giving ``d̂(τ) = Π_t π̂(u_t|x_t)`` (e.g. BC on the demos), or ``None``.
        capacity: initial number of real steps the storage holds (doubled when full).
        action_key: the action key.
        action_bound_eps: relative tanh-bound clamp for the log-probabilities.

    Examples:
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.networks import make_actor
        >>> actor = make_actor(make_env("Pendulum-v1").action_spec, 3, hidden_sizes=(16,))
        >>> def trajectories(n, h=10):
        ...     return TensorDict({"observation": torch.randn(n, h, 3), "action": torch.rand(n, h, 1) * 4 - 2,
        ...                        "mask": torch.ones(n, h, dtype=torch.bool),
        ...                        "absorbing": torch.zeros(n, h, dtype=torch.bool)}, [n, h])
        >>> bank = SampleBank(actor, trajectories(3), capacity=64)
        >>> bank.register_policy()  # the current actor becomes sampling policy 0
        0
        >>> new = trajectories(4)
        >>> bank.extend(new, TrajectoryInfo(torch.full((4,), 10), torch.zeros(4, dtype=torch.bool),
        ...                                 trajectory_log_prob(actor, new), torch.zeros(4, dtype=torch.bool)))
        >>> log_q_samples, log_q_demos = bank.background_log_q(torch.tensor([0, 2]), num_demos=2)
        >>> log_q_samples.shape, log_q_demos.shape, len(bank)
        (torch.Size([2]), torch.Size([3]), 4)
    """

    def __init__(
        self,
        actor: ProbabilisticTensorDictSequential,
        demo_trajectories: TensorDictBase,
        *,
        proposal: Literal["mixture", "own"] = "mixture",
        demo_density: ProbabilisticTensorDictSequential | None = None,
        capacity: int = 65_536,
        action_key: NestedKey = "action",
        action_bound_eps: float = 1e-6,
    ) -> None:
        if proposal not in ("mixture", "own"):
            raise ValueError(f"proposal: expected 'mixture' or 'own', got {proposal!r}.")
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1 steps, got {capacity}.")
        if demo_trajectories.batch_dims != 2 or demo_trajectories.shape[0] < 1:
            raise ValueError(
                f"demo_trajectories: expected [N_demo >= 1, H] trajectories, got {tuple(demo_trajectories.batch_size)}."
            )
        self.proposal = proposal
        self.horizon = int(demo_trajectories.shape[1])
        self.action_key = action_key if isinstance(action_key, str) else tuple(action_key)
        self.action_bound_eps = float(action_bound_eps)
        self._actor = actor
        self._policy = _PolicyEvaluator(actor, action_bound_eps)
        self._shadow = _PolicyEvaluator(copy.deepcopy(actor), action_bound_eps)
        for p in self._shadow.actor.parameters():
            p.requires_grad_(False)
        self._density = _PolicyEvaluator(demo_density, action_bound_eps) if demo_density is not None else None
        self.demos = demo_trajectories
        self._store = PackedTrajectories(self.horizon, capacity=int(capacity))
        self.snapshots: list[dict[str, torch.Tensor]] = []
        # per stored trajectory
        self.table = torch.zeros(0, 0, dtype=torch.float64)  # log q_κ(τ_j), [N, K] (mixture only)
        self.policy_of = torch.zeros(0, dtype=torch.int64)
        self.info = TrajectoryInfo(
            torch.zeros(0, dtype=torch.int64),
            torch.zeros(0, dtype=torch.bool),
            torch.zeros(0, dtype=torch.float64),
            torch.zeros(0, dtype=torch.bool),
        )
        self.sample_log_density = torch.zeros(0, dtype=torch.float64)  # log d̂(τ_j)
        # per demonstration
        self.demo_table = torch.zeros(self.demos.shape[0], 0, dtype=torch.float64)
        self.demo_log_density = (
            _trajectory_log_prob(self._density, self.demos, None, self.action_key, 262_144)[0]
            if self._density is not None
            else torch.zeros(0, dtype=torch.float64)
        )
        self.clamped_actions = 0

    # ------------------------------------------------------------------ storage
    def __len__(self) -> int:
        return len(self._store)

    @property
    def num_policies(self) -> int:
        return len(self.snapshots)

    @property
    def counts(self) -> torch.Tensor:
        """``n_κ``: stored trajectories per policy, ``[K]``."""
        return torch.bincount(self.policy_of, minlength=self.num_policies)

    @property
    def num_steps(self) -> int:
        """Real steps stored (what the memory and the checkpoints grow with)."""
        return self._store.num_steps

    @property
    def replay_buffer(self) -> TensorDictReplayBuffer:
        """The TorchRL replay buffer holding the trajectories' real steps (:class:`PackedTrajectories`)."""
        return self._store.replay_buffer

    def trajectories(self, index: torch.Tensor | slice | None = None) -> TensorDict:
        """Stored trajectories ``[n, H]``, padded as they were given (all by default)."""
        return self._store[slice(None) if index is None else index]

    # ------------------------------------------------------------------ Algorithm 1
    def _score(self, evaluator: _PolicyEvaluator, trajectories: TensorDictBase) -> torch.Tensor:
        value, clamped = _trajectory_log_prob(evaluator, trajectories, None, self.action_key, 262_144)
        self.clamped_actions += clamped
        return value

    def _score_stored(self, evaluator: _PolicyEvaluator) -> torch.Tensor:
        """``log q`` of every stored trajectory from its stored steps (no padding built)."""
        if not len(self):
            return torch.zeros(0, dtype=torch.float64)
        steps, owner = self._store.steps()
        obs, action = steps.get(evaluator.tensor_actor.in_key), steps.get(self.action_key)
        value, clamped = _steps_log_prob(evaluator, obs, action, owner, len(self), 262_144)
        self.clamped_actions += clamped
        return value

    @torch.no_grad()
    def register_policy(self) -> int:
        """Snapshot the actor as the next sampling policy ``q_k``; score the demos (and, for the mixture, every
        stored trajectory) under it. Call it before extending with the trajectories ``q_k`` samples. Returns k."""
        self.snapshots.append(_plain_state(self._actor))
        self.demo_table = torch.cat([self.demo_table, self._score(self._policy, self.demos)[:, None]], 1)
        if self.proposal == "mixture":
            column = self._score_stored(self._policy)
            self.table = torch.cat([self.table, column[:, None]], 1)
        return self.num_policies - 1

    @torch.no_grad()
    def extend(self, trajectories: TensorDictBase, info: TrajectoryInfo) -> None:
        """Append trajectories sampled by the latest registered policy (``info.log_q``: recorded ``log q``)."""
        if self.num_policies == 0:
            raise RuntimeError("SampleBank.extend: register the sampling policy first (register_policy()).")
        n = trajectories.shape[0]
        if n == 0:
            return
        if tuple(trajectories.shape[1:]) != (self.horizon,):
            raise ValueError(
                f"SampleBank.extend: trajectories have horizon {trajectories.shape[1]}, the demos {self.horizon}; pad "
                "samples and demos to the same horizon."
            )
        if not torch.isfinite(info.log_q).all():
            # a log-probability recorded on a saturated tanh action can be infinite: rescore with the clamp
            bad = ~torch.isfinite(info.log_q)
            logger.warning(
                "SampleBank: %d recorded log q are not finite; rescored with the bound clamp.", int(bad.sum())
            )
            info = TrajectoryInfo(info.length, info.terminated, info.log_q.clone(), info.spanning)
            info.log_q[bad] = self._score(self._policy, trajectories[bad])
        keys = list(self.demos.keys(True, True))
        missing = [k for k in keys if k not in trajectories.keys(True, True)]
        if missing:
            raise KeyError(f"SampleBank.extend: the trajectories lack {missing}, which the demos hold.")
        trajectories = trajectories.select(*keys)
        self._store.extend(trajectories, where="SampleBank.extend")
        k = self.num_policies - 1
        self.policy_of = torch.cat([self.policy_of, torch.full((n,), k, dtype=torch.int64)])
        self.info = TrajectoryInfo.cat([self.info, info])
        if self._density is not None:
            self.sample_log_density = torch.cat([self.sample_log_density, self._score(self._density, trajectories)])
        if self.proposal == "mixture":
            rows = torch.empty(n, self.num_policies, dtype=torch.float64)
            for kappa, state in enumerate(self.snapshots):
                if kappa == k:
                    rows[:, kappa] = self._score(self._policy, trajectories)
                else:
                    self._shadow.actor.load_state_dict(state)
                    rows[:, kappa] = self._score(self._shadow, trajectories)
            self.table = torch.cat([self.table, rows], 0)

    # ------------------------------------------------------------------ Algorithm 2
    def _policy_mixture(self, table: torch.Tensor) -> torch.Tensor:
        counts = self.counts.to(torch.float64)
        log_weights = torch.log(counts) - math.log(float(counts.sum()))  # −inf for policies with no sample
        return torch.logsumexp(table + log_weights, -1)

    @torch.no_grad()
    def background_log_q(
        self, sample_index: torch.Tensor, *, num_demos: int, append_demos: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``log z`` of a background batch: the stored trajectories ``sample_index`` (``b_s`` uniform draws) and
        ``num_demos`` appended demonstrations (see the class docstring).

        Returns ``(log_q_samples [b_s], log_q_demos [N_demo])`` (float64; index the second with the demo batch).
        """
        if len(self) == 0:
            raise RuntimeError("SampleBank.background_log_q: D_samp is empty; extend it first.")
        sample_index = torch.as_tensor(sample_index, dtype=torch.int64)
        b_s = sample_index.numel()
        b_d = num_demos if append_demos else 0
        if b_s < 1:
            raise ValueError(f"sample batch: expected >= 1 trajectory, got {b_s}.")
        demo_mix = self._policy_mixture(self.demo_table)
        if self.proposal == "mixture":
            samp_mix = self._policy_mixture(self.table[sample_index])
        else:
            samp_mix = self.info.log_q[sample_index]
        if self._density is None or b_d == 0:
            return samp_mix, demo_mix
        if self.proposal == "own":
            return samp_mix, self.demo_log_density.clone()
        total = b_s + b_d
        log_fd, log_fs = math.log(b_d / total), math.log(b_s / total)
        log_q_samples = torch.logaddexp(log_fd + self.sample_log_density[sample_index], log_fs + samp_mix)
        log_q_demos = torch.logaddexp(log_fd + self.demo_log_density, log_fs + demo_mix)
        return log_q_samples, log_q_demos

    # ------------------------------------------------------------------ diagnostics
    def stats(self) -> dict[str, float]:
        n = len(self)
        return {
            "samples/num_trajectories": float(n),
            "samples/num_steps": float(self.num_steps),
            "samples/num_policies": float(self.num_policies),
            "samples/spanning_fraction": float(self.info.spanning.float().mean()) if n else 0.0,
            "samples/terminated_fraction": float(self.info.terminated.float().mean()) if n else 0.0,
            "samples/clamped_actions": float(self.clamped_actions),
        }

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict[str, Any]:
        """Plain tensors, lists and numbers; the trajectories by their real steps (in proportion to them)."""
        return {
            "num_trajectories": len(self),
            "storage": self._store.state_dict(),
            "snapshots": [dict(s) for s in self.snapshots],
            "table": self.table.clone(),
            "policy_of": self.policy_of.clone(),
            "length": self.info.length.clone(),
            "terminated": self.info.terminated.clone(),
            "log_q": self.info.log_q.clone(),
            "spanning": self.info.spanning.clone(),
            "sample_log_density": self.sample_log_density.clone(),
            "demo_table": self.demo_table.clone(),
            "demo_log_density": self.demo_log_density.clone(),
            "clamped_actions": self.clamped_actions,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["num_trajectories"])
        if int(state["demo_table"].shape[0]) != self.demos.shape[0]:
            raise ValueError(
                f"SampleBank: the checkpoint scored {int(state['demo_table'].shape[0])} demonstrations, this run has "
                f"{self.demos.shape[0]}; resume with the same num_demos."
            )
        self._store = PackedTrajectories(self.horizon)
        if "storage" in state:
            self._store.load_state_dict(state["storage"])
        elif n:  # a checkpoint written before the steps were packed: [n, H] padded trajectories
            self._store.extend(TensorDict(state["trajectories"], batch_size=[n, self.horizon]), where="SampleBank")
        if len(self._store) != n:
            raise ValueError(
                f"SampleBank: the checkpoint lists {n} trajectories, its storage holds {len(self._store)}; the "
                "checkpoint is damaged."
            )
        self.snapshots = [{k: v.clone() for k, v in s.items()} for s in state["snapshots"]]
        self.table = state["table"].clone()
        self.policy_of = state["policy_of"].clone()
        self.info = TrajectoryInfo(
            state["length"].clone(), state["terminated"].clone(), state["log_q"].clone(), state["spanning"].clone()
        )
        self.sample_log_density = state["sample_log_density"].clone()
        self.demo_table = state["demo_table"].clone()
        self.demo_log_density = state["demo_log_density"].clone()
        self.clamped_actions = int(state["clamped_actions"])
