r"""``D_samp`` of Guided Cost Learning when the sampler is trajectory optimisation: linear-Gaussian controllers.

Finn, Levine & Abbeel (2016), arXiv:1603.00448, Algorithm 1, line 6: "update q_k(τ) using D_traj (trajectory
optimisation)". Each iteration ``κ`` produces ``C`` time-varying linear-Gaussian controllers ``q_κ,c`` (one per
initial condition, :func:`~torchrl_irl.control.lg_controller.maxent_controller`); :class:`ControllerBank` keeps
every trajectory sampled from them and their exact log-densities under every past controller set, and hands
:class:`~torchrl_irl.trainers.gcl.GCLCostUpdate` the background batches with their mixture ``log q`` -- the same
interface as :class:`~torchrl_irl.trainers.gcl_samples.SampleBank`, so the cost update is unchanged.

Note:
    **What q is here.** As for the policy-gradient sampler, the dynamics factors ``p(x_1) Π p(x_{t+1}|x_t, u_t)``
    are left out (common to every proposal); the initial states of the ``C`` conditions are draws from the env's
    ``p(x_1)``. The controller set of iteration ``κ`` is one stochastic (non-Markov) policy: pick a condition's
    controller uniformly, follow it, so ``q_κ(τ) = 1/C Σ_c Π_t N(u_t; ū_κ,c,t + K_κ,c,t (x_t − x̄_κ,c,t), Σ_κ,c,t)``,
    a normalised density over action sequences given the states, defined on *any* trajectory (samples from
    any condition, and demonstrations). ``D_samp`` is the balance-heuristic mixture over iterations
    ``z(τ) = Σ_κ (n_κ/N) q_κ(τ)``, each term exact (every trajectory is scored under every stored controller
    set); with ``demo_density`` the appended demos mix in ``d̂`` as in ``SampleBank``:
    ``(b_d/B)·d̂ + (b_s/B)·z``. The controllers read the simulator state (key ``state``), not the observation.
"""

from __future__ import annotations

import logging
import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler

from torchrl_irl.control.lg_controller import LinearGaussianController
from torchrl_irl.data.trajectories import ABSORBING_KEY, MASK_KEY
from torchrl_irl.trainers.gcl_samples import trajectory_log_prob

logger = logging.getLogger(__name__)

__all__ = ["STATE_KEY", "ControllerBank", "controller_set_log_prob"]

STATE_KEY = "state"


def controller_set_log_prob(
    controller: LinearGaussianController,
    trajectories: TensorDictBase,
    *,
    state_key: NestedKey = STATE_KEY,
    action_key: NestedKey = "action",
    chunk_size: int = 256,
) -> torch.Tensor:
    """``log q_κ(τ) = logsumexp_c log q_κ,c(τ) − log C`` of trajectories ``[n, H]`` (real steps only), ``[n]``."""
    n, h = trajectories.shape
    if h > controller.horizon:
        raise ValueError(f"trajectories of horizon {h} are longer than the controllers' ({controller.horizon}).")
    real = trajectories.get(MASK_KEY).bool()
    absorbing = trajectories.get(ABSORBING_KEY, None)
    if absorbing is not None:
        real = real & ~absorbing.bool()
    X, U = trajectories.get(state_key), trajectories.get(action_key)
    out = torch.empty(n, dtype=torch.float64)
    for idx in torch.arange(n).split(chunk_size):
        lp = controller.log_prob(X[idx], U[idx], real[idx])  # (b, C)
        out[idx] = torch.logsumexp(lp, -1) - math.log(controller.num_conditions)
    return out


class ControllerBank:
    r"""All trajectories sampled from linear-Gaussian controllers, with their mixture ``log q`` (module note).

    Args:
        demo_trajectories: the demonstrations ``[N_demo, H]``, with ``state_key`` (the simulator state of each
            step) beside the cost network's keys.

    Keyword Args:
        demo_density: a probabilistic actor giving ``d̂(τ) = Π_t π̂(u_t|x_t)`` for the appended demos (e.g. BC on
            the demos), or ``None`` (demos scored under the controller mixture only).
        capacity: initial number of stored trajectories (doubled when full; nothing is overwritten).
        state_key, action_key: where the state and the action are.

    Examples:
        >>> C, H = 2, 10
        >>> def trajectories(n):
        ...     return TensorDict({"state": torch.randn(n, H, 2), "action": torch.randn(n, H, 1),
        ...                        "mask": torch.ones(n, H, dtype=torch.bool),
        ...                        "absorbing": torch.zeros(n, H, dtype=torch.bool)}, [n, H])
        >>> ctrl = LinearGaussianController(torch.zeros(C, H + 1, 2), torch.zeros(C, H, 1), torch.zeros(C, H, 1, 2),
        ...                                 torch.eye(1).expand(C, H, 1, 1).clone())
        >>> bank = ControllerBank(trajectories(3))
        >>> bank.register_controller(ctrl)
        0
        >>> bank.extend(trajectories(4))
        >>> log_q_samples, log_q_demos = bank.background_log_q(torch.tensor([0, 2]), num_demos=2)
        >>> log_q_samples.shape, log_q_demos.shape, len(bank)
        (torch.Size([2]), torch.Size([3]), 4)
    """

    def __init__(
        self,
        demo_trajectories: TensorDictBase,
        *,
        demo_density: ProbabilisticTensorDictSequential | None = None,
        capacity: int = 1024,
        state_key: NestedKey = STATE_KEY,
        action_key: NestedKey = "action",
    ) -> None:
        if demo_trajectories.batch_dims != 2 or demo_trajectories.shape[0] < 1:
            raise ValueError(
                f"demo_trajectories: expected [N_demo >= 1, H] trajectories, got {tuple(demo_trajectories.batch_size)}."
            )
        if state_key not in demo_trajectories.keys(True, True):
            raise KeyError(
                f"ControllerBank: the demo trajectories lack {state_key!r}, the simulator state the controllers read; "
                "add it (torchrl_irl.trainers.gcl_ilqr.state_from_observation)."
            )
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1 trajectories, got {capacity}.")
        self.demos = demo_trajectories
        self.horizon = int(demo_trajectories.shape[1])
        self.state_key, self.action_key = state_key, action_key
        self._capacity = int(capacity)
        self._rb = self._make_buffer(self._capacity)
        self.controllers: list[LinearGaussianController] = []
        self.table = torch.zeros(0, 0, dtype=torch.float64)  # log q_κ(τ_j), [N, K]
        self.policy_of = torch.zeros(0, dtype=torch.int64)
        self.terminated = torch.zeros(0, dtype=torch.bool)
        self.demo_table = torch.zeros(self.demos.shape[0], 0, dtype=torch.float64)
        self._density = demo_density
        self.sample_log_density = torch.zeros(0, dtype=torch.float64)
        self.demo_log_density = (
            trajectory_log_prob(self._density, self.demos, action_key=action_key)
            if self._density is not None
            else torch.zeros(0, dtype=torch.float64)
        )

    @staticmethod
    def _make_buffer(capacity: int) -> TensorDictReplayBuffer:
        return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), sampler=RandomSampler())

    def __len__(self) -> int:
        return len(self._rb)

    @property
    def num_policies(self) -> int:
        return len(self.controllers)

    @property
    def counts(self) -> torch.Tensor:
        return torch.bincount(self.policy_of, minlength=self.num_policies)

    def trajectories(self, index: torch.Tensor | slice | None = None) -> TensorDict:
        """Stored trajectories ``[n, H]`` (all by default)."""
        return self._rb.storage[slice(0, len(self)) if index is None else index]

    def _score(self, controller: LinearGaussianController, trajectories: TensorDictBase) -> torch.Tensor:
        return controller_set_log_prob(controller, trajectories, state_key=self.state_key, action_key=self.action_key)

    @torch.no_grad()
    def register_controller(self, controller: LinearGaussianController) -> int:
        """Add iteration ``κ``'s controller set; score the demos and every stored trajectory under it. Returns κ."""
        self.controllers.append(controller)
        self.demo_table = torch.cat([self.demo_table, self._score(controller, self.demos)[:, None]], 1)
        column = self._score(controller, self.trajectories()) if len(self) else torch.zeros(0, dtype=torch.float64)
        self.table = torch.cat([self.table, column[:, None]], 1)
        return self.num_policies - 1

    @torch.no_grad()
    def extend(self, trajectories: TensorDictBase, terminated: torch.Tensor | None = None) -> None:
        """Append trajectories sampled from the latest registered controller set; score them under every set."""
        if self.num_policies == 0:
            raise RuntimeError("ControllerBank.extend: register the controllers first (register_controller()).")
        n = trajectories.shape[0]
        if n == 0:
            return
        if tuple(trajectories.shape[1:]) != (self.horizon,):
            raise ValueError(
                f"ControllerBank.extend: trajectories have horizon {trajectories.shape[1]}, the demos {self.horizon}."
            )
        keys = list(self.demos.keys(True, True))
        missing = [k for k in keys if k not in trajectories.keys(True, True)]
        if missing:
            raise KeyError(f"ControllerBank.extend: the trajectories lack {missing}, which the demos hold.")
        trajectories = trajectories.select(*keys)
        if len(self) + n > self._capacity:
            old = self.trajectories()
            while self._capacity < len(self) + n:
                self._capacity *= 2
            self._rb = self._make_buffer(self._capacity)
            self._rb.extend(old)
        self._rb.extend(trajectories)
        rows = torch.stack([self._score(c, trajectories) for c in self.controllers], 1)
        self.table = torch.cat([self.table, rows], 0)
        self.policy_of = torch.cat([self.policy_of, torch.full((n,), self.num_policies - 1, dtype=torch.int64)])
        term = torch.zeros(n, dtype=torch.bool) if terminated is None else terminated.reshape(n).bool()
        self.terminated = torch.cat([self.terminated, term])
        if self._density is not None:
            extra = trajectory_log_prob(self._density, trajectories, action_key=self.action_key)
            self.sample_log_density = torch.cat([self.sample_log_density, extra])

    def _mixture(self, table: torch.Tensor) -> torch.Tensor:
        counts = self.counts.to(torch.float64)
        log_weights = torch.log(counts) - math.log(float(counts.sum()))  # −inf for a set with no sample
        return torch.logsumexp(table + log_weights, -1)

    @torch.no_grad()
    def background_log_q(
        self, sample_index: torch.Tensor, *, num_demos: int, append_demos: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``log z`` of a background batch (see :meth:`SampleBank.background_log_q
        <torchrl_irl.trainers.gcl_samples.SampleBank.background_log_q>`): ``(log_q_samples, log_q_demos)``."""
        if len(self) == 0:
            raise RuntimeError("ControllerBank.background_log_q: D_samp is empty; extend it first.")
        sample_index = torch.as_tensor(sample_index, dtype=torch.int64)
        b_s, b_d = sample_index.numel(), (num_demos if append_demos else 0)
        if b_s < 1:
            raise ValueError(f"sample batch: expected >= 1 trajectory, got {b_s}.")
        samp_mix = self._mixture(self.table[sample_index])
        demo_mix = self._mixture(self.demo_table)
        if self._density is None or b_d == 0:
            return samp_mix, demo_mix
        total = b_s + b_d
        log_fd, log_fs = math.log(b_d / total), math.log(b_s / total)
        log_q_samples = torch.logaddexp(log_fd + self.sample_log_density[sample_index], log_fs + samp_mix)
        log_q_demos = torch.logaddexp(log_fd + self.demo_log_density, log_fs + demo_mix)
        return log_q_samples, log_q_demos

    # -- checkpoints -------------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything but the demos (rebuilt by the caller): the stored trajectories, every controller set, the
        log-density tables and the counters; plain tensors and lists (the checkpoints refuse pickles)."""
        return {
            "capacity": self._capacity,
            "trajectories": self.trajectories().to_dict() if len(self) else {},
            "controllers": [
                {"X": c.X, "U": c.U, "K": c.K, "cov": c.cov, "wrap": list(c.wrap)} for c in self.controllers
            ],
            "table": self.table,
            "policy_of": self.policy_of,
            "terminated": self.terminated,
            "demo_table": self.demo_table,
            "sample_log_density": self.sample_log_density,
            "demo_log_density": self.demo_log_density,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` in place (the demos must be the ones the bank was built with)."""
        if tuple(state["demo_table"].shape[:1]) != (self.demos.shape[0],):
            raise ValueError(
                f"ControllerBank.load_state_dict: the checkpoint scored {state['demo_table'].shape[0]} demo "
                f"trajectories, this bank holds {self.demos.shape[0]}; resume with the same num_demos."
            )
        self._capacity = int(state["capacity"])
        self._rb = self._make_buffer(self._capacity)
        n = int(state["table"].shape[0])
        if n:
            self._rb.extend(TensorDict(dict(state["trajectories"]), batch_size=[n, self.horizon]))
        self.controllers = [
            LinearGaussianController(c["X"], c["U"], c["K"], c["cov"], tuple(c["wrap"])) for c in state["controllers"]
        ]
        self.table, self.policy_of, self.terminated = state["table"], state["policy_of"], state["terminated"]
        self.demo_table = state["demo_table"]
        self.sample_log_density, self.demo_log_density = state["sample_log_density"], state["demo_log_density"]

    def register_policy(self) -> int:
        raise RuntimeError("ControllerBank: the sampler is a set of controllers; call register_controller(controller).")

    def stats(self) -> dict[str, float]:
        n = len(self)
        return {
            "samples/num_trajectories": float(n),
            "samples/num_policies": float(self.num_policies),
            "samples/terminated_fraction": float(self.terminated.float().mean()) if n else 0.0,
        }
