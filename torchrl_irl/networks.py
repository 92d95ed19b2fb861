"""Policy, value and Q-value networks shared by the experts, the recipes and the tests.

Every builder reads the env's specs, so a network always matches the env it will act in. Architectures are
described by a small JSON-able ``spec`` dict (stored beside shipped expert weights) so that
:func:`~torchrl_irl.data.load_expert` can rebuild a policy without the recipe that trained it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from tensordict.nn.distributions import AddStateIndependentNormalScale
from torch import nn
from torchrl.data import Categorical, OneHot, TensorSpec
from torchrl.modules import MLP, OneHotCategorical, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.modules.distributions import MaskedCategorical  # noqa: F401  (re-exported for discrete users)

__all__ = [
    "is_discrete",
    "make_actor",
    "make_discrete_qvalue",
    "make_qvalue",
    "make_value",
    "probabilistic_actor",
    "soft_q_policy",
]


def is_discrete(action_spec: TensorSpec) -> bool:
    """Whether an action spec is discrete (integer index or one-hot)."""
    return isinstance(action_spec, (Categorical, OneHot)) or not action_spec.dtype.is_floating_point


def _action_dim(action_spec: TensorSpec) -> int:
    if isinstance(action_spec, Categorical):
        return int(action_spec.space.n)
    if isinstance(action_spec, OneHot):
        return int(action_spec.space.n)
    return int(action_spec.shape[-1])


def make_actor(
    action_spec: TensorSpec,
    obs_dim: int,
    *,
    hidden_sizes: Sequence[int] = (256, 256),
    activation: str = "relu",
    in_key: str = "observation",
    state_dependent_scale: bool = True,
    scale_lb: float = 1e-4,
) -> ProbabilisticActor:
    """A stochastic actor: tanh-Gaussian (continuous, bounded by the action spec) or categorical (discrete).

    Writes ``action``, ``action_log_prob`` (the key TorchRL's PPO/SAC losses read) and the distribution
    parameters (``loc``/``scale`` or ``logits``).
    """
    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    n_out = _action_dim(action_spec)
    if is_discrete(action_spec):
        net = MLP(in_features=obs_dim, out_features=n_out, num_cells=list(hidden_sizes), activation_class=act)
        return probabilistic_actor(TensorDictModule(net, in_keys=[in_key], out_keys=["logits"]), action_spec)
    if state_dependent_scale:
        net = nn.Sequential(
            MLP(in_features=obs_dim, out_features=2 * n_out, num_cells=list(hidden_sizes), activation_class=act),
            NormalParamExtractor(scale_mapping=f"biased_softplus_1.0_{scale_lb}"),
        )
    else:
        net = nn.Sequential(
            MLP(in_features=obs_dim, out_features=n_out, num_cells=list(hidden_sizes), activation_class=act),
            # a learned log-std vector (the PPO/TRPO convention), broadcast over the batch: scale = exp(θ)
            AddStateIndependentNormalScale(n_out, scale_mapping="exp"),
        )
    return probabilistic_actor(TensorDictModule(net, in_keys=[in_key], out_keys=["loc", "scale"]), action_spec)


def probabilistic_actor(module: TensorDictModule, action_spec: TensorSpec) -> ProbabilisticActor:
    """The ``ProbabilisticActor`` over a parameter module: ``logits`` → categorical (one-hot for a ``OneHot``
    spec) for discrete actions, ``loc``/``scale`` → ``TanhNormal`` bounded by the spec for continuous ones.

    Writes ``action`` and ``action_log_prob`` (the key TorchRL's PPO/SAC losses read).
    """
    if is_discrete(action_spec):
        dist_cls = OneHotCategorical if isinstance(action_spec, OneHot) else torch.distributions.Categorical
        return ProbabilisticActor(
            module, in_keys=["logits"], spec=action_spec, distribution_class=dist_cls, return_log_prob=True
        )
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )


def make_qvalue(
    action_spec: TensorSpec,
    obs_dim: int,
    *,
    hidden_sizes: Sequence[int] = (256, 256),
    in_key: str = "observation",
    activation: str = "tanh",
) -> ValueOperator:
    """Q(s, a) for continuous actions, writing ``state_action_value``.

    ``activation``: the hidden layers' (``"tanh"``, TorchRL's ``MLP`` default and the recipes'; ``"relu"``, as
    Stable-Baselines3's SAC critics)."""
    if activation not in ("tanh", "relu"):
        raise ValueError(f"make_qvalue: activation must be 'tanh' or 'relu', got {activation!r}.")
    act = {"relu": nn.ReLU, "tanh": nn.Tanh}[activation]
    net = MLP(
        in_features=obs_dim + _action_dim(action_spec),
        out_features=1,
        num_cells=list(hidden_sizes),
        activation_class=act,
    )
    return ValueOperator(net, in_keys=[in_key, "action"])


def make_value(obs_dim: int, *, hidden_sizes: Sequence[int] = (64, 64), in_key: str = "observation") -> ValueOperator:
    """V(s), writing ``state_value``."""
    net = MLP(in_features=obs_dim, out_features=1, num_cells=list(hidden_sizes), activation_class=nn.Tanh)
    return ValueOperator(net, in_keys=[in_key])


def make_discrete_qvalue(
    num_actions: int,
    obs_dim: int,
    *,
    hidden_sizes: Sequence[int] = (256, 256),
    in_key: str = "observation",
) -> TensorDictModule:
    """``Q(s, ·)`` for discrete actions: one value per action, written under ``action_value`` (``[*, num_actions]``)."""
    if num_actions < 2:
        raise ValueError(f"num_actions: expected >= 2 discrete actions, got {num_actions}.")
    net = MLP(in_features=obs_dim, out_features=num_actions, num_cells=list(hidden_sizes))
    return TensorDictModule(net, in_keys=[in_key], out_keys=["action_value"])


class _Temperature(nn.Module):
    """``logits = Q / α`` (a fixed temperature, not trained)."""

    def __init__(self, alpha: float) -> None:
        super().__init__()
        if not alpha > 0:
            raise ValueError(f"alpha: the soft-Q temperature must be > 0, got {alpha}.")
        self.alpha = float(alpha)

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return q / self.alpha


def soft_q_policy(qvalue: TensorDictModule, action_spec: TensorSpec, *, alpha: float) -> ProbabilisticActor:
    """The soft-optimal policy of a discrete Q-function, ``π(a|s) = softmax(Q(s, ·) / α)``, as a TorchRL actor.

    Shares ``qvalue``'s parameters (it is a view, not a copy); its deterministic action (evaluation) is
    ``argmax_a Q(s, a)``. Writes ``action`` (one-hot for a ``OneHot`` spec, else an index) and
    ``action_log_prob``.
    """
    if not is_discrete(action_spec):
        raise ValueError(f"soft_q_policy: expected a discrete action spec, got {type(action_spec).__name__}.")
    logits = TensorDictModule(_Temperature(alpha), in_keys=list(qvalue.out_keys), out_keys=["logits"])
    return probabilistic_actor(TensorDictSequential(qvalue, logits), action_spec)
