"""The input adapters of a loaded reward: what its network was trained on, computed from the raw keys an env writes.

A network trained on the frozen normalised observation (``observation_norm``) is wrapped in :class:`NormalisedInputs`,
which computes it from the raw ``observation`` with the stored statistics; DAC's ``[observation_norm, absorbing
indicator]`` input is :func:`absorbing_features`, written the way the replay wrote it (:func:`write_absorbing_features`).
A reward artefact (:mod:`torchrl_irl.rewards.artefact`) wraps its network in them when it loads (:func:`inputs_view`),
so the loaded reward reads the keys an env writes and a user cannot feed it the wrong one.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_irl.envs import NORM_KEY
from torchrl_irl.rewards.networks import AIRLRewardNet

__all__ = ["NormalisedInputs", "absorbing_features", "inputs_view", "nested_key", "write_absorbing_features"]


def nested_key(key: Any) -> Any:
    """A key as JSON or ``in_keys`` hold it, as TensorDict reads it: an array a tuple, a one-part one its string."""
    if isinstance(key, list | tuple):
        key = tuple(key)
        return key[0] if len(key) == 1 else key
    return key


def absorbing_features(obs: torch.Tensor, absorbing: torch.Tensor) -> torch.Tensor:
    """DAC's observation with the absorbing indicator: ``[obs, 0]`` on real states, ``[0, ..., 0, 1]`` on ``s_a``.

    ``absorbing``: bool ``[*, 1]``. The one definition the replay rows (:mod:`torchrl_irl.trainers.dac_data`) and
    an exported DAC reward share, so a reloaded reward sees bitwise the inputs the discriminator was trained on.

    Examples:
        >>> absorbing_features(torch.tensor([[2.0, 3.0]]), torch.tensor([[True]])).tolist()
        [[0.0, 0.0, 1.0]]
    """
    flag = absorbing.to(obs.dtype)
    return torch.cat([obs * (1 - flag), flag], -1)


def write_absorbing_features(
    tensordict: TensorDictBase, key: str, *, on_termination: bool = True, obs_key: str = NORM_KEY
) -> TensorDictBase:
    """DAC's view of raw-keyed transitions, in place: ``key`` = :func:`absorbing_features` of ``obs_key``.

    Indicator 0 at the root; under ``next`` the absorbing state where ``("next", "terminated")`` is set
    (``on_termination``: a DAC run with ``absorbing_state=true``; 0 where the flag is absent or it is off), and then
    ``("next", "terminated")`` is replaced by a cleared flag (a new tensor), as in the replay rows of
    :func:`~torchrl_irl.trainers.dac_data.dac_transitions`: the episode goes on in the absorbing state, so AIRL's
    ``γ·h(s_a)`` counts on the terminating transition.
    """
    keys = tensordict.keys(include_nested=True)
    for prefix in ((), ("next",)):
        if (*prefix, obs_key) not in keys:
            continue
        obs = tensordict.get((*prefix, obs_key))
        flag = torch.zeros(*obs.shape[:-1], 1, dtype=torch.bool, device=obs.device)
        if prefix and on_termination and ("next", "terminated") in keys:
            flag = tensordict.get(("next", "terminated")).reshape(flag.shape).bool()
        tensordict.set((*prefix, key), absorbing_features(obs, flag))
    if on_termination and ("next", "terminated") in keys:
        tensordict.set(("next", "terminated"), torch.zeros_like(tensordict.get(("next", "terminated"))))
    return tensordict


class NormalisedInputs(TensorDictModuleBase):
    """Run ``module`` on raw observations: write ``observation_norm`` (root and ``next``) from ``observation``.

    ``(observation − loc) / scale`` -- the arithmetic of :meth:`torchrl_irl.envs.ObsNormStats.apply`, so the
    values equal those the network saw in training. ``in_keys`` are the module's with every ``observation_norm``
    replaced by the raw ``observation``.

    ``absorbing_key`` (a DAC reward): the module reads ``absorbing_key`` = :func:`absorbing_features` of
    ``observation_norm`` instead (written by :func:`write_absorbing_features`, ``on_termination`` as there);
    where it reads the next one with ``on_termination``, ``("next", "terminated")`` is read too (and the module
    sees it cleared, as the replay rows were).
    """

    def __init__(
        self,
        module: TensorDictModuleBase,
        loc: torch.Tensor,
        scale: torch.Tensor,
        *,
        absorbing_key: str | None = None,
        on_termination: bool = True,
    ) -> None:
        super().__init__()
        self.module = module
        self.register_buffer("loc", loc.clone())
        self.register_buffer("scale", scale.clone())
        self.absorbing_key = absorbing_key
        self.on_termination = bool(on_termination)
        normed = {NORM_KEY} if absorbing_key is None else {NORM_KEY, absorbing_key}

        def raw(key):
            if key in normed:
                return ["observation"]
            if isinstance(key, tuple) and key[-1] in normed:
                reads_flag = on_termination and key[-1] == absorbing_key and key[:-1] == ("next",)
                extra = [("next", "terminated")] if reads_flag else []
                return [(*key[:-1], "observation"), *extra]
            return [key]

        self.in_keys = list(dict.fromkeys(k for key in module.in_keys for k in raw(nested_key(key))))
        self.out_keys = list(module.out_keys)

    @property
    def absorbing_tail_key(self) -> NestedKey | None:
        """The wrapped reward's absorbing-tail key (a :class:`~torchrl_irl.rewards.cost.CostReward` with a horizon
        prices the absorbing steps of a termination itself), ``None`` for any other."""
        return getattr(self.module, "absorbing_tail_key", None)

    @property
    def absorbing_reward(self) -> torch.Tensor:
        """The wrapped reward's per-step reward of an absorbing step (with :attr:`absorbing_tail_key`)."""
        return self.module.absorbing_reward

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for prefix in ((), ("next",)):
            key = (*prefix, "observation")
            if key in tensordict.keys(include_nested=True):
                tensordict.set((*prefix, NORM_KEY), (tensordict.get(key) - self.loc) / self.scale)
        if self.absorbing_key is not None:
            write_absorbing_features(tensordict, self.absorbing_key, on_termination=self.on_termination)
        return self.module(tensordict)


def inputs_view(
    network: TensorDictModuleBase, spec: dict[str, Any], state: dict[str, Any], *, g_only: bool = False
) -> TensorDictModuleBase:
    """``network`` (or AIRL's unshaped ``g``) wrapped to read raw observations where it was trained on normalised."""
    if g_only:
        if not isinstance(network, AIRLRewardNet):
            raise ValueError(
                f"form='g': only AIRL's reward network has an unshaped g, this artefact holds "
                f"{spec['network']['builder']!r} (form {spec['form']!r})."
            )
        network = network.g
    if spec.get("observation_normalised"):
        network = NormalisedInputs(
            network,
            state["obs_norm"]["loc"],
            state["obs_norm"]["scale"],
            absorbing_key=spec.get("absorbing_indicator_key"),
            on_termination=spec.get("absorbing_on_termination", True),
        )
    return network
