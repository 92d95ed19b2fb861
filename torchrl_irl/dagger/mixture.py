"""DAgger's blended policy ``π_i = β_i π* + (1 − β_i) π̂_i`` as a TorchRL policy module."""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs import ExplorationType, set_exploration_type

from torchrl_irl.dagger.schedules import check_probability

logger = logging.getLogger(__name__)

__all__ = ["EXPERT_ACTED_KEY", "MixturePolicy"]

EXPERT_ACTED_KEY = "expert_acted"


def _keys(module: TensorDictModuleBase, who: str) -> list[NestedKey]:
    if not isinstance(module, TensorDictModuleBase):
        raise TypeError(
            f"{who}: expected a TorchRL policy (TensorDictModule reading in_keys, writing 'action'), got "
            f"{type(module).__name__}. Wrap a plain callable in tensordict.nn.TensorDictModule."
        )
    return [k if isinstance(k, str) else tuple(k) for k in module.in_keys]


class MixturePolicy(TensorDictModuleBase):
    r"""Per-step mixture of an expert and a learner: the expert acts with probability ``beta``.

    Ross, Gordon & Bagnell (2011), arXiv:1011.0686, Algorithm 3.1: round ``i`` of DAgger samples trajectories
    with ``π_i = β_i π* + (1 − β_i) π̂_i``. At every step and for every env of a batch, a coin ``u ~ U[0, 1)``
    is drawn from the policy's own ``generator`` and the expert's action is executed where ``u < β``, the
    learner's elsewhere. ``expert_acted`` records which one acted (bool, batch shape).

    Only the policies that are needed run: the expert is not called when no coin picked it (``β = 0``), the
    learner not when every coin picked the expert (``β = 1``). Both act under ``exploration_type``
    (default deterministic: π̂_i is the learner's mode, and the expert's label is its mode too).

    Set ``beta`` between rounds (``mixture.beta = schedule(i)``); checkpoint the coin generator with
    :class:`~torchrl_irl.trainers.GeneratorState` so that a resumed run draws the same coins.

    Args:
        expert: the expert π* (TorchRL policy writing ``action_key``).
        learner: the learner π̂ (TorchRL policy writing ``action_key``).

    Keyword Args:
        beta: probability that the expert acts. Default 1.
        generator: the coin generator; default a fresh ``torch.Generator`` seeded with 0.
        action_key: the action written by both policies and by the mixture. Default ``"action"``.
        expert_acted_key: where the coin's outcome is written. Default ``"expert_acted"``.
        exploration_type: how both policies act. Default ``ExplorationType.DETERMINISTIC``.

    Keys read: the union of both policies' ``in_keys``. Keys written: ``action_key``, ``expert_acted_key``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> expert = TensorDictModule(lambda x: torch.ones(*x.shape[:-1], 1), ["observation"], ["action"])
        >>> learner = TensorDictModule(lambda x: -torch.ones(*x.shape[:-1], 1), ["observation"], ["action"])
        >>> mix = MixturePolicy(expert, learner, beta=0.5, generator=torch.Generator().manual_seed(0))
        >>> td = mix(TensorDict({"observation": torch.zeros(1000, 3)}, [1000]))
        >>> bool(((td["action"] > 0).squeeze(-1) == td["expert_acted"]).all())
        True
        >>> 0.45 < td["expert_acted"].float().mean().item() < 0.55
        True
    """

    def __init__(
        self,
        expert: TensorDictModuleBase,
        learner: TensorDictModuleBase,
        *,
        beta: float = 1.0,
        generator: torch.Generator | None = None,
        action_key: NestedKey = "action",
        expert_acted_key: NestedKey = EXPERT_ACTED_KEY,
        exploration_type: ExplorationType = ExplorationType.DETERMINISTIC,
    ) -> None:
        super().__init__()
        expert_keys = _keys(expert, "expert")
        learner_keys = _keys(learner, "learner")
        self.expert = expert
        self.learner = learner
        self.in_keys = list(dict.fromkeys(expert_keys + learner_keys))
        self.action_key = action_key if isinstance(action_key, str) else tuple(action_key)
        self.expert_acted_key = expert_acted_key if isinstance(expert_acted_key, str) else tuple(expert_acted_key)
        self.out_keys = [self.action_key, self.expert_acted_key]
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.exploration_type = exploration_type
        self.beta = beta

    @property
    def beta(self) -> float:
        return self._beta

    @beta.setter
    def beta(self, value: float) -> None:
        self._beta = check_probability(value, "beta")

    def _act(self, policy: TensorDictModuleBase, tensordict: TensorDictBase, who: str) -> torch.Tensor:
        out = policy(tensordict.select(*policy.in_keys, strict=False).copy())
        action = out.get(self.action_key, None)
        if action is None:
            raise KeyError(
                f"MixturePolicy: the {who} wrote {sorted(map(str, out.keys(True, True)))} but not the action key "
                f"{self.action_key!r}. Pass action_key=... naming the policies' action output."
            )
        return action

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        # One coin per step and per env, drawn whatever beta is, so the coin stream does not depend on beta.
        use_expert = torch.rand(batch, generator=self.generator) < self._beta
        with set_exploration_type(self.exploration_type):
            if bool(use_expert.all()):
                action = self._act(self.expert, tensordict, "expert")
            elif not bool(use_expert.any()):
                action = self._act(self.learner, tensordict, "learner")
            else:
                expert_action = self._act(self.expert, tensordict, "expert")
                learner_action = self._act(self.learner, tensordict, "learner")
                if expert_action.shape != learner_action.shape:
                    raise ValueError(
                        f"MixturePolicy: expert action shape {tuple(expert_action.shape)} != learner action shape "
                        f"{tuple(learner_action.shape)}; both must act in the env's action space."
                    )
                mask = use_expert.reshape(*batch, *([1] * (expert_action.dim() - len(batch))))
                action = torch.where(mask, expert_action, learner_action)
        tensordict.set(self.action_key, action)
        tensordict.set(self.expert_acted_key, use_expert)
        return tensordict

    def __repr__(self) -> str:
        return f"{type(self).__name__}(beta={self._beta}, in_keys={self.in_keys}, out_keys={self.out_keys})"
