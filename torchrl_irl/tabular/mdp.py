"""Finite MDPs in torch: sparse successor-slot transitions, features, initial distribution, horizon, discount.

Transitions are stored in a *successor-slot* layout: every state ``s`` lists its ``K`` possible successor states
``successors[s, k]`` (shared by all actions), and ``successor_probs[s, a, k] = p(successors[s, k] | s, a)``.
A dense ``(S, A, S)`` tensor or a torch sparse (COO / CSR) matrix is converted to this layout on construction.

Why this layout (and not ``torch.sparse`` CSR products, or a list of successors per ``(s, a)``):

* **Log space.** The backward pass of Ziebart et al. (2008) needs ``log sum_s' p(s'|s,a) exp V(s')``, a
  ``logsumexp`` over successors, which a sparse matrix product cannot do without leaving log space. With slots
  it is one gather ``V[successors]`` and a ``logsumexp`` over the ``K`` axis.
* **Few, shared slots.** Grid worlds have ``K = 5`` successors per state for *all* actions and the same noise
  in every state, so ``successor_probs`` is one ``(A, K)`` matrix. The backup ``sum_s' p(s'|s,a) V(s')`` is a
  gather of ``S*K`` values and one ``(A, K) @ (K, S)`` BLAS product; the forward pass is one
  ``(K, A) @ (A, S)`` product and a gather of each state's predecessor slots (every grid state is the
  successor of exactly 5 slots). That is ``S*K`` indexed reads per step instead of ``S*A*K`` for a
  per-``(s, a)`` layout, and no scatter-add (serial on CPU; kept as the fallback for uneven in-degrees).
* **Action-major kernels.** Internally ``Q`` and ``pi`` are ``(A, S)``, so reductions over actions are
  vectorised across states (a reduction over a trailing axis of size 5 is several times slower on CPU).

``benchmarks/tabular_maxent.py`` times the same passes with ``torch.sparse`` CSR products and with a dense numpy
implementation (``benchmarks/results/tabular_maxent_timing.md``).

Why this file is long (~640 lines): it holds one data structure, :class:`FiniteMDP`, with the conversions into its
slot layout and the validation of every input (each with an error naming the argument and the fix); the
:class:`~torchrl_irl.tabular.demos.Demonstrations` checked against it are in ``demos.py``, the solvers that use
them in ``solvers.py``.

Example:
    >>> import torch
    >>> from torchrl_irl.tabular import FiniteMDP
    >>> p = torch.tensor([[[0.9, 0.1], [0.0, 1.0]], [[1.0, 0.0], [0.5, 0.5]]], dtype=torch.float64)
    >>> mdp = FiniteMDP(p, features=torch.eye(2, dtype=torch.float64), horizon=3)
    >>> mdp.num_states, mdp.num_actions, mdp.num_successors
    (2, 2, 2)
    >>> torch.allclose(mdp.dense_transitions(), p)
    True
"""

from __future__ import annotations

import copy
import logging
from typing import Any

import torch
from torch import Tensor

logger = logging.getLogger(__name__)

__all__ = ["FiniteMDP"]


def shape_of(x: Tensor) -> tuple[int, ...]:
    return tuple(x.shape)


def action_major(reward: Tensor) -> Tensor:
    """A reward ``(S,)`` as ``(1, S)``, or ``(S, A)`` as a contiguous ``(A, S)``."""
    return reward.unsqueeze(0) if reward.dim() == 1 else reward.T.contiguous()


_LOG2E = 1.4426950408889634


def exp(x: Tensor) -> Tensor:
    """``exp(x)`` computed as ``exp2(x * log2(e))``.

    Why: with the torch 2.13 CPU wheel, ``exp``, ``log``, ``sqrt``, ``tanh``, ``softmax`` and ``logsumexp``
    take a multi-threaded kernel path even for tiny tensors (``exp2``, ``log1p``, ``expm1`` do not). When the
    cores are shared with other jobs every such call waits for a descheduled worker thread: ~10 ms instead of
    ~3 us for a (5, 64) tensor with 2 threads on 2 busy cores, which made DP passes on an 8x8 grid 160x slower.
    The extra relative error of ``exp2(x * log2 e)`` is ``|x| * 2^-53`` in float64.
    """
    return torch.exp2(x * _LOG2E)


def logsumexp(x: Tensor, dim: int) -> Tensor:
    """``log sum exp`` along ``dim`` with the max-shift (exact, no epsilon), like ``torch.logsumexp``.

    The shifted sum lies in ``[1, n]``, so ``log`` is taken as ``log1p(sum - 1)`` (accurate there); see
    :func:`exp` for why neither ``torch.logsumexp`` nor ``torch.log`` is used on the hot path.
    """
    m = x.amax(dim, keepdim=True)
    m.clamp_(min=torch.finfo(x.dtype).min)  # an all -inf slice gives -inf, not nan (-inf - -inf)
    e = (x - m).mul_(_LOG2E).exp2_()
    return torch.log1p(e.sum(dim).sub_(1.0)).add_(m.squeeze(dim))


def _default_atol(dtype: torch.dtype) -> float:
    return 1e-6 if dtype == torch.float64 else 1e-4


class FiniteMDP:
    """A finite MDP with a known model: ``S`` states, ``A`` actions, features, ``p0``, horizon and discount.

    Why 12 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    Args:
        transitions: ``p(s'|s,a)`` as a dense ``(S, A, S)`` tensor, a torch sparse COO ``(S, A, S)`` tensor, or
            a sparse COO / CSR ``(S*A, S)`` matrix (row ``s*A + a``). Leave it ``None`` and pass
            ``successors`` and ``successor_probs`` to give the slot layout directly.

    Keyword Args:
        successors: ``(S, K)`` int64, ``successors[s, k]`` is the ``k``-th possible successor of state ``s``.
        successor_probs: ``(S, A, K)`` or, when the same in every state, ``(A, K)`` probabilities
            ``p(successors[s, k] | s, a)``; each ``(s, a)`` row sums to 1.
        features: state features ``(S, d)`` or state-action features ``(S, A, d)``.
        horizon: number of decisions ``T`` per trajectory (``s_0, a_0, ..., s_{T-1}, a_{T-1}``), or ``None``
            for an infinite, discounted horizon (then ``discount < 1``).
        discount: ``gamma`` in ``(0, 1]``; quantities are sums of ``gamma^t`` weighted terms.
        initial_distribution: ``p0`` over states, ``(S,)``; uniform when ``None``.
        reward: the true reward ``(S,)`` or ``(S, A)`` when known (worlds set it), for evaluation only; IRL
            learners never read it.
        dtype: floating dtype of every probability, feature and value (default ``float64``: the occupancy
            tests need 1e-3 agreement after hundreds of DP steps).
        grid_shape: ``(height, width)`` for grid worlds (state ``s = row * width + col``), used for plots.
        atol: tolerance on the row sums of the transition probabilities and on ``p0``.
        info: free-form metadata (object positions of an objectworld, ...).

    Raises:
        ValueError: for a non-stochastic row, wrong shapes, an invalid horizon or discount; the message names
            the argument, the expected and actual value, and the fix.
        TypeError: for a non-tensor or a non-floating/non-integer dtype where one is required.
    """

    def __init__(
        self,
        transitions: Tensor | None = None,
        *,
        successors: Tensor | None = None,
        successor_probs: Tensor | None = None,
        features: Tensor,
        horizon: int | None,
        discount: float = 1.0,
        initial_distribution: Tensor | None = None,
        reward: Tensor | None = None,
        dtype: torch.dtype = torch.float64,
        grid_shape: tuple[int, int] | None = None,
        atol: float | None = None,
        info: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
            raise TypeError(f"dtype: expected a floating torch dtype (torch.float64 or torch.float32), got {dtype!r}.")
        self.dtype = dtype
        atol = _default_atol(dtype) if atol is None else float(atol)
        if transitions is not None:
            if successors is not None or successor_probs is not None:
                raise ValueError(
                    "transitions: give either `transitions` or (`successors`, `successor_probs`), not both. "
                    "Fix: drop one of them."
                )
            successors, successor_probs = _slots_from_transitions(transitions, dtype)
        elif successors is None or successor_probs is None:
            raise ValueError(
                "transitions: missing. Expected `transitions` (dense (S, A, S) or sparse) or both `successors` "
                "(S, K) and `successor_probs` (S, A, K) / (A, K). Fix: pass one of the two forms."
            )
        self.successors, self.successor_probs = _check_slots(successors, successor_probs, dtype, atol)
        self.num_states, self.num_successors = self.successors.shape
        self.num_actions = self.successor_probs.shape[-2]
        self._build_operators()
        self.features = _check_features(features, self.num_states, self.num_actions, dtype)
        self.horizon, self.discount = _check_horizon(horizon, discount)
        self.initial_distribution = _check_initial(initial_distribution, self.num_states, dtype, atol)
        self.log_initial_distribution = torch.log(self.initial_distribution)  # -inf where p0 = 0
        self.reward = (
            None if reward is None else _check_reward(reward, self.num_states, self.num_actions, dtype, "reward")
        )
        if grid_shape is not None:
            h, w = (int(v) for v in grid_shape)
            if h * w != self.num_states:
                raise ValueError(
                    f"grid_shape: expected height * width == num_states ({self.num_states}), got {grid_shape} "
                    f"({h * w} cells). Fix: pass the (height, width) of the grid, or None."
                )
            grid_shape = (h, w)
        self.grid_shape = grid_shape
        self.info = dict(info or {})

    # ------------------------------------------------------------------ properties
    @property
    def shared_successor_probs(self) -> bool:
        """Whether ``successor_probs`` is one ``(A, K)`` matrix shared by all states (the fast grid path)."""
        return self.successor_probs.dim() == 2

    @property
    def device(self) -> torch.device:
        """Where the MDP's tensors live (and so where its solvers run): see :meth:`to`."""
        return self.successor_probs.device

    @property
    def feature_dim(self) -> int:
        return int(self.features.shape[-1])

    @property
    def state_action_features(self) -> bool:
        """Whether the features are per state-action ``(S, A, d)`` rather than per state ``(S, d)``."""
        return self.features.dim() == 3

    @property
    def finite_horizon(self) -> bool:
        return self.horizon is not None

    def time_weights(self, num_steps: int | None = None) -> Tensor:
        """``gamma^t`` for ``t = 0 .. num_steps-1`` (default: the horizon)."""
        n = self.horizon if num_steps is None else num_steps
        if n is None:
            raise ValueError("num_steps: required for an infinite-horizon MDP (horizon=None). Fix: pass num_steps.")
        return self.discount ** torch.arange(n, dtype=self.dtype, device=self.device)

    def __repr__(self) -> str:
        probs = "shared (A, K)" if self.shared_successor_probs else "(S, A, K)"
        return (
            f"FiniteMDP(num_states={self.num_states}, num_actions={self.num_actions}, num_successors="
            f"{self.num_successors}, successor_probs={probs}, features={shape_of(self.features)}, horizon="
            f"{self.horizon}, discount={self.discount}, dtype={self.dtype})"
        )

    # ------------------------------------------------------------------ transition operators
    # The DP passes run in an *action-major* layout: Q and pi as (A, S), successor values as (K, S). Reductions
    # over actions or slots are then reductions over the outer axis of a contiguous tensor (vectorised across
    # states); the same reductions over a trailing axis of size 5 are 3-5x slower on CPU.
    def _build_operators(self) -> None:
        s, k = self.successors.shape
        self._succ_ks_flat = self.successors.T.contiguous().view(-1)  # slot-major: entry k*S + s
        probs = self.successor_probs
        if probs.dim() == 2:
            self._probs_ak = probs  # (A, K)
            self._log_probs_ak = torch.log(probs).unsqueeze(-1)  # (A, K, 1); exact -inf on impossible slots
        else:
            self._probs_aks = probs.permute(1, 2, 0).contiguous()  # (A, K, S)
            self._log_probs_ak = torch.log(self._probs_aks)
        self.log_successor_probs = torch.log(probs)
        # Every slot possible for every action (grids with wind > 0): the Ziebart 2008 log-sum over successors can
        # be shifted by the per-state max and done as one BLAS product, exactly (see log_backup_as).
        self._full_support = probs.dim() == 2 and bool((probs > 0).all())
        # Forward pass: mu'(s') = sum over the slots (k, s) that lead to s'. When every state is the successor of
        # few slots (grids: exactly 5), gather them through a padded predecessor table (a dense (K_in, S) read)
        # instead of a scatter-add, which is serial on CPU; otherwise fall back to scatter_add_.
        counts = torch.bincount(self._succ_ks_flat, minlength=s)
        k_in = int(counts.max())
        self._pred_flat: Tensor | None = None
        self.num_predecessors = k_in
        self._pred_padded = bool((counts != k_in).any())
        if k_in <= 2 * k:
            order = torch.argsort(self._succ_ks_flat, stable=True)
            targets = self._succ_ks_flat[order]
            rank = torch.arange(order.numel()) - (torch.cumsum(counts, 0) - counts)[targets]
            pred = torch.full((k_in, s), k * s, dtype=torch.long)  # k*s: a padding entry that holds 0
            pred[rank, targets] = order
            self._pred_flat = pred.view(-1)

    def _slot_values(self, values: Tensor) -> Tensor:
        return values.index_select(0, self._succ_ks_flat).view(self.num_successors, self.num_states)

    def backup_as(self, reward_as: Tensor, values: Tensor, discount: float) -> Tensor:
        """Action-major Bellman backup ``r + gamma * E[V(s')]``: ``reward_as`` is ``(1, S)`` or ``(A, S)``;
        returns ``(A, S)``."""
        nxt = self._slot_values(values)
        if self.shared_successor_probs:
            q = torch.mm(self._probs_ak, nxt)
        else:
            q = (self._probs_aks * nxt.unsqueeze(0)).sum(1)
        if discount != 1.0:
            q.mul_(discount)
        return q.add_(reward_as)

    def successor_logits_as(self, values: Tensor) -> Tensor:
        """``log p(s_k|s,a) + V(s_k)`` for every slot, action-major ``(A, K, S)`` (``-inf`` on impossible slots)."""
        return self._log_probs_ak + self._slot_values(values).unsqueeze(0)

    def log_backup_as(self, reward_as: Tensor, values: Tensor) -> Tensor:
        """Ziebart et al. 2008 backup ``r + log sum_s' p(s'|s,a) exp V(s')`` in log space; ``(A, S)``.

        General case: a ``logsumexp`` over the ``(A, K, S)`` successor logits. When every slot has ``p > 0``
        (shared noise, e.g. grids with wind), shifting by the per-state max ``m_s = max_k V(s_k)`` is exact
        and keeps the sum in ``[min p, 1]`` (no underflow), so it becomes ``m + log(P @ exp(V_slots - m))``:
        one ``(A, K) @ (K, S)`` product instead of ``A*K*S`` exponentials.
        """
        if not self._full_support:
            return logsumexp(self.successor_logits_as(values), dim=1).add_(reward_as)
        e, m = self._shifted_slot_exp(values)
        z = torch.mm(self._probs_ak, e)  # (A, S), in [min p, 1]
        return torch.log1p(z.sub_(1.0)).add_(m).add_(reward_as)

    def _shifted_slot_exp(self, values: Tensor) -> tuple[Tensor, Tensor]:
        nxt = self._slot_values(values)
        m = nxt.amax(0)
        return exp(nxt - m), m

    def tilted_push_forward_as(self, mass_as: Tensor, next_values: Tensor) -> Tensor:
        """Push a mass ``(A, S)`` through the *tilted* dynamics ``p(s'|s,a) exp V(s') / sum_s'' p(s''|s,a) exp V(s'')``.

        The forward pass of the Ziebart et al. 2008 trajectory distribution (see
        :func:`~torchrl_irl.tabular.soft_visitation`); returns ``(S,)``.
        """
        if not self._full_support:
            logits = self.successor_logits_as(next_values)  # (A, K, S)
            cond = exp(logits - logsumexp(logits, 1).unsqueeze(1))  # softmax over successor slots
            return self.push_forward_slots_ks((cond * mass_as.unsqueeze(1)).sum(0))
        e, _ = self._shifted_slot_exp(next_values)  # (K, S)
        z = torch.mm(self._probs_ak, e)  # (A, S) normaliser of each (s, a)
        return self.push_forward_slots_ks(e.mul_(torch.mm(self._probs_ak.T, mass_as / z)))

    def push_forward_as(self, mass_as: Tensor) -> Tensor:
        """``mu'(s') = sum_{s,a} m(a,s) p(s'|s,a)`` for an action-major mass ``(A, S)``; returns ``(S,)``."""
        if self.shared_successor_probs:
            slot = torch.mm(self._probs_ak.T, mass_as)  # (K, S)
        else:
            slot = (self._probs_aks * mass_as.unsqueeze(1)).sum(0)
        return self.push_forward_slots_ks(slot)

    def push_forward_slots_ks(self, slot_mass_ks: Tensor) -> Tensor:
        """Move a per-slot mass ``(K, S)`` (slot ``k`` of state ``s``) onto the successor states; ``(S,)``."""
        flat = slot_mass_ks.reshape(-1)
        if self._pred_flat is None:
            out = torch.zeros(self.num_states, dtype=flat.dtype, device=flat.device)
            return out.scatter_add_(0, self._succ_ks_flat, flat)
        if self._pred_padded:  # padding entries point one past the end, at a 0
            flat = torch.cat([flat, flat.new_zeros(1)])
        return flat.index_select(0, self._pred_flat).view(self.num_predecessors, self.num_states).sum(0)

    # state-major conveniences (S, A) built on the action-major kernels
    def backup(self, reward: Tensor, values: Tensor, discount: float) -> Tensor:
        """Bellman backup ``r(s,a) + gamma * sum_s' p(s'|s,a) V(s')`` for ``reward`` ``(S,)`` or ``(S, A)``; ``(S, A)``."""
        return self.backup_as(action_major(reward), values, discount).T

    def expected_next(self, values: Tensor) -> Tensor:
        """``E[V(s') | s, a] = sum_s' p(s'|s,a) V(s')`` for a value vector ``(S,)``; returns ``(S, A)``."""
        return self.backup_as(values.new_zeros(1, 1), values, 1.0).T

    def log_expected_exp_next(self, values: Tensor) -> Tensor:
        """``log sum_s' p(s'|s,a) exp V(s')`` in log space (``logsumexp`` over the successor slots); ``(S, A)``."""
        return self.log_backup_as(values.new_zeros(1, 1), values).T

    def push_forward(self, state_action_mass: Tensor) -> Tensor:
        """``mu'(s') = sum_{s,a} m(s,a) p(s'|s,a)`` for a mass ``m`` of shape ``(S, A)``; returns ``(S,)``."""
        return self.push_forward_as(state_action_mass.T.contiguous())

    def full_successor_probs(self) -> Tensor:
        """``successor_probs`` expanded to ``(S, A, K)``."""
        if self.shared_successor_probs:
            return self.successor_probs.expand(self.num_states, -1, -1)
        return self.successor_probs

    def dense_transitions(self) -> Tensor:
        """The dense ``(S, A, S)`` transition tensor (small MDPs only: ``S*S*A`` numbers)."""
        s, a, k = self.num_states, self.num_actions, self.num_successors
        if s * s * a > 2**28:
            raise ValueError(
                f"dense_transitions: an (S, A, S) = ({s}, {a}, {s}) tensor would hold {s * s * a} numbers. "
                "Fix: use the slot layout (expected_next / push_forward) for MDPs this large."
            )
        dense = torch.zeros(s, a, s, dtype=self.dtype)
        idx = self.successors.unsqueeze(1).expand(s, a, k)
        return dense.scatter_add_(2, idx, self.full_successor_probs().contiguous())

    def sparse_transitions(self) -> Tensor:
        """The transitions as a coalesced sparse COO ``(S*A, S)`` matrix (row ``s*A + a``)."""
        s, a, k = self.num_states, self.num_actions, self.num_successors
        rows = torch.arange(s * a).repeat_interleave(k)
        cols = self.successors.unsqueeze(1).expand(s, a, k).reshape(-1)
        vals = self.full_successor_probs().reshape(-1)
        keep = vals > 0
        return torch.sparse_coo_tensor(
            torch.stack([rows[keep], cols[keep]]), vals[keep], (s * a, s), check_invariants=False
        ).coalesce()

    def sample_next(self, states: Tensor, actions: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Sample ``s' ~ p(.|s, a)`` for batches of states and actions (same shape); returns int64 states."""
        probs = self.full_successor_probs()[states.reshape(-1), actions.reshape(-1)]
        slot = torch.multinomial(probs, 1, generator=generator).squeeze(-1)
        return self.successors[states.reshape(-1), slot].view(states.shape)

    # ------------------------------------------------------------------ rewards and features
    def check_reward(self, reward: Tensor, name: str = "reward") -> Tensor:
        """Validate a reward ``(S,)`` or ``(S, A)`` for this MDP and cast it to the MDP dtype."""
        return _check_reward(reward, self.num_states, self.num_actions, self.dtype, name)

    def state_action_reward(self, reward: Tensor) -> Tensor:
        """A state reward ``(S,)`` broadcast to ``(S, A)`` (a state-action reward is returned as is)."""
        return reward.unsqueeze(-1).expand(-1, self.num_actions) if reward.dim() == 1 else reward

    def feature_expectations(self, state_action_visitation: Tensor) -> Tensor:
        """``sum_{s,a} D(s,a) phi(s,a)`` for a visitation ``D`` of shape ``(S, A)``; returns ``(d,)``."""
        if self.state_action_features:
            return torch.einsum("sa,sad->d", state_action_visitation, self.features)
        return state_action_visitation.sum(-1) @ self.features

    def to(self, dtype: torch.dtype | None = None, *, device: torch.device | str | None = None) -> FiniteMDP:
        """A copy of this MDP with every floating tensor in ``dtype`` and every tensor on ``device``.

        The copy is built and validated on the CPU, then its tensors (the operators precomputed for the solvers
        included) move to ``device``; the solvers allocate their buffers on :attr:`device`, so a DP iteration
        runs there (``benchmarks/gpu.py`` times one on a GPU).
        """
        if dtype is None:
            dtype = self.dtype
        if device is not None and self.device != torch.device(device):
            base = self if self.device.type == "cpu" else self._moved(torch.device("cpu"))
            return base.to(dtype)._moved(torch.device(device))
        return FiniteMDP(
            successors=self.successors,
            successor_probs=self.successor_probs.to(dtype),
            features=self.features.to(dtype),
            horizon=self.horizon,
            discount=self.discount,
            initial_distribution=self.initial_distribution.to(dtype),
            reward=None if self.reward is None else self.reward.to(dtype),
            dtype=dtype,
            grid_shape=self.grid_shape,
            info=self.info,
            atol=max(_default_atol(dtype), _default_atol(self.dtype)),
        )

    def _moved(self, device: torch.device) -> FiniteMDP:
        out = copy.copy(self)
        for name, value in vars(out).items():
            if isinstance(value, Tensor):
                setattr(out, name, value.to(device))
        return out


# ---------------------------------------------------------------------- validation helpers
def _slots_from_transitions(transitions: Tensor, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """Convert dense / sparse transitions into the (successors, successor_probs) slot layout, vectorised."""
    if not isinstance(transitions, Tensor):
        raise TypeError(
            f"transitions: expected a torch.Tensor (dense (S, A, S), sparse COO (S, A, S) or COO/CSR (S*A, S)), "
            f"got {type(transitions).__name__}. Fix: torch.as_tensor(transitions)."
        )
    layout = transitions.layout
    if layout == torch.strided:
        if transitions.dim() != 3 or transitions.shape[0] != transitions.shape[2]:
            raise ValueError(
                f"transitions: expected a dense tensor of shape (S, A, S) with p(s'|s,a) at [s, a, s'], got shape "
                f"{shape_of(transitions)}. Fix: reshape to (num_states, num_actions, num_states)."
            )
        s, a, _ = transitions.shape
        if not transitions.is_floating_point():
            raise TypeError(
                f"transitions: expected a floating dtype, got {transitions.dtype}. Fix: .to(torch.float64)."
            )
        _check_probability_rows(transitions.to(dtype), "transitions", _default_atol(dtype), dense_last=True)
        nz = transitions.nonzero(as_tuple=True)
        s_idx, a_idx, sp_idx = nz
        vals = transitions[nz]
    else:
        coo = transitions.to_sparse_coo() if layout != torch.sparse_coo else transitions
        coo = coo.coalesce()
        idx, vals = coo.indices(), coo.values()
        if coo.dim() == 3 and coo.shape[0] == coo.shape[2]:
            s, a, _ = coo.shape
            s_idx, a_idx, sp_idx = idx[0], idx[1], idx[2]
        elif coo.dim() == 2:
            rows, s = coo.shape
            if rows % s != 0:
                raise ValueError(
                    f"transitions: a sparse matrix must have shape (S*A, S) (row s*A + a), got {shape_of(coo)} whose "
                    f"row count {rows} is not a multiple of S={s}. Fix: build it as (num_states*num_actions, "
                    "num_states)."
                )
            a = rows // s
            s_idx, a_idx, sp_idx = idx[0] // a, idx[0] % a, idx[1]
        else:
            raise ValueError(
                f"transitions: expected a sparse (S, A, S) or (S*A, S) tensor, got shape {shape_of(coo)}. "
                "Fix: reshape it."
            )
        if not vals.is_floating_point():
            raise TypeError(f"transitions: expected floating values, got {vals.dtype}. Fix: .to(torch.float64).")
        if (vals < 0).any() or not torch.isfinite(vals).all():
            raise ValueError(
                "transitions: probabilities must be finite and non-negative; found "
                f"{int((vals < 0).sum())} negative and {int((~torch.isfinite(vals)).sum())} non-finite entries. "
                "Fix: clip or recompute the transition model."
            )
        keep = vals != 0
        s_idx, a_idx, sp_idx, vals = s_idx[keep], a_idx[keep], sp_idx[keep], vals[keep]
    s, a = int(s), int(a)
    # unique (s, s') pairs, sorted by s then s', give each state its successor slots.
    pair_key = s_idx * s + sp_idx
    uniq, inverse = torch.unique(pair_key, return_inverse=True)
    pair_s = uniq // s
    counts = torch.bincount(pair_s, minlength=s)
    k = max(int(counts.max()) if counts.numel() else 1, 1)
    start = torch.cumsum(counts, 0) - counts
    slot_of_pair = torch.arange(uniq.numel()) - start[pair_s]
    successors = torch.arange(s).unsqueeze(1).repeat(1, k)  # padding slots point at s itself with p = 0
    successors[pair_s, slot_of_pair] = uniq % s
    probs = torch.zeros(s, a, k, dtype=dtype)
    probs.index_put_((s_idx, a_idx, slot_of_pair[inverse]), vals.to(dtype), accumulate=True)
    if s > 1 and torch.equal(probs, probs[:1].expand_as(probs)):
        # same noise in every state: keep one (A, K) matrix (fast BLAS path), cf. module docstring.
        probs = probs[0].clone()
    return successors, probs


def _check_probability_rows(probs: Tensor, name: str, atol: float, dense_last: bool = False) -> None:
    if not torch.isfinite(probs).all():
        bad = (~torch.isfinite(probs)).nonzero()[0].tolist()
        raise ValueError(
            f"{name}: probabilities must be finite; first non-finite entry at index {bad}. Fix: recompute it."
        )
    if (probs < 0).any():
        bad = (probs < 0).nonzero()[0].tolist()
        raise ValueError(
            f"{name}: probabilities must be non-negative; first negative entry at index {bad} "
            f"(value {probs[tuple(bad)].item():.4g}). Fix: clip to 0 and renormalise the rows."
        )
    sums = probs.sum(-1)
    off = (sums - 1).abs() > atol
    if off.any():
        first = off.nonzero()[0].tolist()
        where = ", ".join(f"{n}={i}" for n, i in zip(("s", "a"), first, strict=False))
        what = "transitions[s, a, :]" if dense_last else f"{name}[s, a, :]"
        raise ValueError(
            f"{name}: every row {what} must sum to 1 (a distribution over next states); row ({where}) sums to "
            f"{sums[tuple(first)].item():.6g}, and {int(off.sum())} of {sums.numel()} rows are off by more than "
            f"{atol:g}. Fix: normalise with p / p.sum(-1, keepdim=True), or send the missing mass to an absorbing "
            "state."
        )


def _check_slots(successors: Tensor, probs: Tensor, dtype: torch.dtype, atol: float) -> tuple[Tensor, Tensor]:
    if not isinstance(successors, Tensor) or successors.dtype not in (torch.int64, torch.int32):
        raise TypeError(
            f"successors: expected an int64 tensor (S, K) of state indices, got "
            f"{getattr(successors, 'dtype', type(successors).__name__)}. Fix: successors.long()."
        )
    if successors.dim() != 2 or successors.shape[1] < 1:
        raise ValueError(
            f"successors: expected shape (num_states, num_successors), got {shape_of(successors)}. "
            "Fix: one row of successor state indices per state."
        )
    s = successors.shape[0]
    if successors.min() < 0 or successors.max() >= s:
        raise ValueError(
            f"successors: state indices must lie in [0, {s - 1}], got range [{int(successors.min())}, "
            f"{int(successors.max())}]. Fix: index states 0..num_states-1."
        )
    if not isinstance(probs, Tensor) or not probs.is_floating_point():
        raise TypeError(f"successor_probs: expected a floating tensor, got {getattr(probs, 'dtype', type(probs))}.")
    k = successors.shape[1]
    if probs.dim() == 3 and (probs.shape[0] != s or probs.shape[2] != k):
        raise ValueError(
            f"successor_probs: expected shape (num_states={s}, num_actions, num_successors={k}) or (num_actions, "
            f"{k}), got {shape_of(probs)}. Fix: one probability per (state, action, successor slot)."
        )
    if probs.dim() == 2 and probs.shape[1] != k:
        raise ValueError(
            f"successor_probs: expected shape (num_actions, num_successors={k}) for probabilities shared by all "
            f"states, got {shape_of(probs)}. Fix: match the number of successor slots."
        )
    if probs.dim() not in (2, 3):
        raise ValueError(f"successor_probs: expected 2 or 3 dimensions, got shape {shape_of(probs)}.")
    probs = probs.to(dtype).contiguous()
    _check_probability_rows(probs, "successor_probs", atol)
    return successors.long().contiguous(), probs


def _check_features(features: Tensor, s: int, a: int, dtype: torch.dtype) -> Tensor:
    if not isinstance(features, Tensor):
        raise TypeError(f"features: expected a torch.Tensor, got {type(features).__name__}. Fix: torch.as_tensor(x).")
    if features.dim() == 2:
        ok = features.shape[0] == s
    elif features.dim() == 3:
        ok = features.shape[0] == s and features.shape[1] == a
    else:
        ok = False
    if not ok or features.shape[-1] < 1:
        raise ValueError(
            f"features: expected state features of shape (num_states={s}, feature_dim) or state-action features "
            f"(num_states={s}, num_actions={a}, feature_dim), got {shape_of(features)}. Fix: one feature row per "
            "state (or per state-action pair)."
        )
    if not (features.is_floating_point() or features.dtype in (torch.bool, torch.int64, torch.int32, torch.uint8)):
        raise TypeError(f"features: expected a numeric dtype, got {features.dtype}.")
    features = features.to(dtype)
    if not torch.isfinite(features).all():
        bad = (~torch.isfinite(features)).nonzero()[0].tolist()
        raise ValueError(f"features: must be finite; first non-finite entry at index {bad}. Fix: replace inf/NaN.")
    return features.contiguous()


def _check_horizon(horizon: int | None, discount: float) -> tuple[int | None, float]:
    if isinstance(discount, bool) or not isinstance(discount, (int, float)) or not (0.0 < float(discount) <= 1.0):
        raise ValueError(f"discount: expected a number in (0, 1], got {discount!r}. Fix: e.g. discount=0.99 or 1.0.")
    discount = float(discount)
    if horizon is None:
        if discount >= 1.0:
            raise ValueError(
                "horizon: None (infinite horizon) needs discount < 1, got discount=1.0, for which values diverge. "
                "Fix: pass a finite horizon=T, or a discount in (0, 1)."
            )
        return None, discount
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(
            f"horizon: expected a positive int (number of decisions per trajectory) or None, got {horizon!r}. "
            "Fix: e.g. horizon=50, or horizon=None with discount < 1."
        )
    return int(horizon), discount


def _check_initial(p0: Tensor | None, s: int, dtype: torch.dtype, atol: float) -> Tensor:
    if p0 is None:
        return torch.full((s,), 1.0 / s, dtype=dtype)
    if not isinstance(p0, Tensor):
        raise TypeError(f"initial_distribution: expected a torch.Tensor of shape ({s},), got {type(p0).__name__}.")
    if shape_of(p0) != (s,):
        raise ValueError(
            f"initial_distribution: expected shape (num_states,) = ({s},), got {shape_of(p0)}. "
            "Fix: one probability per state."
        )
    p0 = p0.to(dtype)
    if (p0 < 0).any() or not torch.isfinite(p0).all() or abs(float(p0.sum()) - 1.0) > atol:
        raise ValueError(
            f"initial_distribution: expected a probability vector (non-negative, sum 1), got sum {float(p0.sum()):.6g}"
            f" and min {float(p0.min()):.4g}. Fix: p0 / p0.sum()."
        )
    return p0.contiguous()


def _check_reward(reward: Tensor, s: int, a: int, dtype: torch.dtype, name: str) -> Tensor:
    if not isinstance(reward, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor of shape ({s},) or ({s}, {a}), got {type(reward).__name__}.")
    if shape_of(reward) not in ((s,), (s, a)):
        raise ValueError(
            f"{name}: expected shape (num_states,) = ({s},) or (num_states, num_actions) = ({s}, {a}), got "
            f"{shape_of(reward)}. Fix: one reward per state (or per state-action pair)."
        )
    reward = reward.to(dtype)
    if not torch.isfinite(reward).all():
        raise ValueError(f"{name}: must be finite, found {int((~torch.isfinite(reward)).sum())} inf/NaN entries.")
    return reward
