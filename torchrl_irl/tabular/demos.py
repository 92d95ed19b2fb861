"""Tabular demonstrations: ``N`` trajectories of ``T`` (state, action) index pairs, validated against a
:class:`~torchrl_irl.tabular.mdp.FiniteMDP` and exported in the TED demo format of :mod:`torchrl_irl.data`."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict
from torch import Tensor

from torchrl_irl.tabular.mdp import FiniteMDP, shape_of

__all__ = ["Demonstrations"]


@dataclass
class Demonstrations:
    """Tabular demonstrations: ``N`` trajectories of ``T`` (state, action) pairs, validated on construction.

    Args:
        states: int64 ``(N, T)``, ``s_0 .. s_{T-1}`` of each trajectory.
        actions: int64 ``(N, T)``, ``a_0 .. a_{T-1}``.
        final_states: optional int64 ``(N,)``, the state reached after the last action (needed only to export
            TED transitions with :meth:`to_tensordict`).

    Raises:
        ValueError / TypeError: for empty sets, mismatched shapes, non-integer indices.
    """

    states: Tensor
    actions: Tensor
    final_states: Tensor | None = None

    def __post_init__(self) -> None:
        for name in ("states", "actions"):
            x = getattr(self, name)
            if not isinstance(x, Tensor) or x.dtype not in (torch.int64, torch.int32, torch.int16, torch.uint8):
                raise TypeError(
                    f"demos.{name}: expected an integer tensor of shape (num_demos, length), got "
                    f"{getattr(x, 'dtype', type(x).__name__)}. Fix: pass indices as torch.long."
                )
            if x.dim() != 2:
                raise ValueError(f"demos.{name}: expected shape (num_demos, length), got {shape_of(x)}.")
            setattr(self, name, x.long())
        if self.states.shape != self.actions.shape:
            raise ValueError(
                f"demos: states {shape_of(self.states)} and actions {shape_of(self.actions)} must have the same shape "
                "(num_demos, length). Fix: one action per visited state."
            )
        n, t = self.states.shape
        if n == 0 or t == 0:
            raise ValueError(f"demos: empty demonstration set ({n} trajectories of length {t}). Fix: give >= 1 step.")
        if self.final_states is not None:
            if shape_of(self.final_states) != (n,):
                raise ValueError(f"demos.final_states: expected shape ({n},), got {shape_of(self.final_states)}.")
            self.final_states = self.final_states.long()

    @property
    def num_demos(self) -> int:
        return int(self.states.shape[0])

    @property
    def length(self) -> int:
        return int(self.states.shape[1])

    def __len__(self) -> int:
        return self.num_demos

    def select(self, n: int) -> Demonstrations:
        """The first ``n`` trajectories."""
        if not 1 <= n <= self.num_demos:
            raise ValueError(f"num_demos: expected 1 <= num_demos <= {self.num_demos}, got {n}.")
        fs = None if self.final_states is None else self.final_states[:n]
        return Demonstrations(self.states[:n], self.actions[:n], fs)

    def validate_for(self, mdp: FiniteMDP) -> Demonstrations:
        """Check indices, length against the horizon, and that every transition is possible in ``mdp``.

        Raises:
            ValueError: naming the trajectory and step of the first bad entry.
        """
        s, a = mdp.num_states, mdp.num_actions
        for name, x, hi in (("states", self.states, s), ("actions", self.actions, a)):
            bad = (x < 0) | (x >= hi)
            if bad.any():
                i, t = bad.nonzero()[0].tolist()
                raise ValueError(
                    f"demos.{name}: indices must lie in [0, {hi - 1}]; trajectory {i} step {t} has {int(x[i, t])}. "
                    "Fix: demos from another MDP? Regenerate them for this one."
                )
        if mdp.horizon is not None and self.length != mdp.horizon:
            raise ValueError(
                f"demos: trajectories have length {self.length} but the MDP horizon is {mdp.horizon}; MaxEnt "
                "visitation counts compare like with like only at equal lengths. Fix: sample demos with "
                f"num_steps={mdp.horizon}, or build the MDP with horizon={self.length}."
            )
        nxt = self.states[:, 1:]
        if self.final_states is not None:
            nxt = torch.cat([nxt, self.final_states[:, None]], 1)
        cur_s, cur_a = self.states[:, : nxt.shape[1]], self.actions[:, : nxt.shape[1]]
        if nxt.numel():
            slot_states = mdp.successors[cur_s]  # (N, T', K)
            slot_probs = mdp.full_successor_probs()[cur_s, cur_a]  # (N, T', K)
            possible = ((slot_states == nxt.unsqueeze(-1)) & (slot_probs > 0)).any(-1)
            if not possible.all():
                i, t = (~possible).nonzero()[0].tolist()
                raise ValueError(
                    f"demos: trajectory {i} step {t} goes from state {int(cur_s[i, t])} with action "
                    f"{int(cur_a[i, t])} to state {int(nxt[i, t])}, which has probability 0 under the MDP. "
                    "Fix: demos recorded in a different MDP (grid size, wind, action order)?"
                )
        return self

    def state_action_visitation(self, mdp: FiniteMDP) -> Tensor:
        """Empirical discounted visitation ``D_D(s,a) = (1/N) sum_i sum_t gamma^t [s_t=s, a_t=a]``, ``(S, A)``."""
        s, a = mdp.num_states, mdp.num_actions
        weights = mdp.time_weights(self.length).expand(self.num_demos, -1).reshape(-1)
        flat = (self.states * a + self.actions).reshape(-1)
        counts = torch.zeros(s * a, dtype=mdp.dtype).index_add_(0, flat, weights)
        return (counts / self.num_demos).view(s, a)

    def start_distribution(self, mdp: FiniteMDP) -> Tensor:
        """Empirical distribution of the start states ``s_0``, ``(S,)``."""
        counts = torch.bincount(self.states[:, 0], minlength=mdp.num_states).to(mdp.dtype)
        return counts / self.num_demos

    def state_visitation(self, mdp: FiniteMDP) -> Tensor:
        """Empirical discounted state visitation ``(S,)``."""
        return self.state_action_visitation(mdp).sum(-1)

    def feature_expectations(self, mdp: FiniteMDP) -> Tensor:
        """Empirical discounted feature expectations ``(1/N) sum_i sum_t gamma^t phi(s_t, a_t)``, ``(d,)``."""
        return mdp.feature_expectations(self.state_action_visitation(mdp))

    def to_tensordict(self, mdp: FiniteMDP, *, reward: Tensor | None = None):
        """Export as a flat TED TensorDict in the :mod:`torchrl_irl.data` demo format.

        ``observation`` holds the state features (float32), ``state`` / ``("next", "state")`` the indices,
        ``action`` the int64 action index, ``("next", "reward")`` the MDP's true reward (for reporting), and
        the last step of each trajectory is ``truncated`` (the horizon is a time limit, not a termination).
        """
        if self.final_states is None:
            raise ValueError(
                "demos.final_states: needed to export TED transitions (the state after the last action). "
                "Fix: sample demos with torchrl_irl.tabular.sample_trajectories, which records it."
            )
        if mdp.state_action_features:
            raise ValueError("to_tensordict: needs state features (S, d) as observations, got state-action features.")
        n, t = self.states.shape
        nxt = torch.cat([self.states[:, 1:], self.final_states[:, None]], 1)
        reward = mdp.reward if reward is None else mdp.check_reward(reward)
        if reward is None:
            rew = torch.zeros(n, t)
        else:
            rew = reward[self.states] if reward.dim() == 1 else reward[self.states, self.actions]
        last = torch.zeros(n, t, 1, dtype=torch.bool)
        last[:, -1] = True
        td = TensorDict(
            {
                "observation": mdp.features[self.states].float(),
                "state": self.states,
                "action": self.actions,
                "episode": torch.arange(n).unsqueeze(1).expand(n, t),
                "step": torch.arange(t).unsqueeze(0).expand(n, t),
                "next": {
                    "observation": mdp.features[nxt].float(),
                    "state": nxt,
                    "reward": rew.float().unsqueeze(-1),
                    "done": last.clone(),
                    "terminated": torch.zeros_like(last),
                    "truncated": last.clone(),
                },
            },
            batch_size=[n, t],
        )
        return td.reshape(-1)
