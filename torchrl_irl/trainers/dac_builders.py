"""Builders of DAC's parts from its typed groups (:mod:`torchrl_irl.config.dac`): the discriminator (GAIL's or
AIRL's) with the learned reward that prices every replay sample, its loss and update; TorchRL's ``SACLoss`` with its
optimiser, soft update and step (continuous actions; discrete ones train soft Q-learning,
:func:`~torchrl_irl.trainers.offpolicy.make_soft_q_update`). :mod:`torchrl_irl.trainers.dac` has the loop and why
the learner is trained on AIRL's ``f``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from torchrl.data import TensorSpec
from torchrl.objectives import LossModule, SACLoss, SoftUpdate

from torchrl_irl.config.dac import DACDiscriminatorConfig
from torchrl_irl.config.offpolicy import SACConfig, check_learner_keys
from torchrl_irl.devices import to_device
from torchrl_irl.networks import is_discrete
from torchrl_irl.objectives.airl import AIRLDiscriminatorLoss
from torchrl_irl.objectives.gail import GAILDiscriminatorLoss
from torchrl_irl.rewards.artefact import build_reward_network, reward_network_spec
from torchrl_irl.rewards.networks import LOGITS_KEY
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.dac_data import ABSORBING_KEY, DAC_OBS_KEY
from torchrl_irl.trainers.updates import DiscriminatorUpdate
from torchrl_irl.trainers.updates_sac import SACUpdate

__all__ = [
    "DACDiscriminator",
    "check_dac_inputs",
    "make_dac_discriminator",
    "make_sac_update",
]


def check_dac_inputs(
    env_id: str,
    action_spec: TensorSpec,
    *,
    meta: dict | None,
    stop_at_score: float | None,
    learner: SACConfig | None = None,
) -> None:
    """DAC's refusals before its networks are built: ``stop_at_score`` (an expert-normalised score) needs demos
    with the expert's and random returns; a key of the learner the action space does not train, changed from its
    default (SAC's ``activation``, ``alpha_init``, ``sac_fast_path`` on discrete actions, where the learner is soft
    Q-learning; ``soft_q_alpha`` on continuous ones), would do nothing, so it is refused
    (:func:`~torchrl_irl.config.offpolicy.check_learner_keys`, the check SQIL's config shares; the recipes run it
    in their pre-check too, on the env's profile).

    Raises:
        ValueError: ``stop_at_score`` without metadata, or a changed key of the other learner; the message names
            the fix.
    """
    if stop_at_score is not None and meta is None:
        raise ValueError(
            f"stop_at_score={stop_at_score}: the score is expert-normalised, and these demos carry no expert and "
            "random returns (metadata.json); set stop_at_score=null or use demos with metadata."
        )
    if learner is None:
        return
    discrete = is_discrete(action_spec)
    actions = f"{type(action_spec).__name__} (discrete) actions" if discrete else "continuous actions"
    check_learner_keys("DAC", env_id, learner, discrete=discrete, actions=actions)


@dataclass
class DACDiscriminator:
    """The discriminator side of DAC, as :func:`make_dac_discriminator` builds it.

    Attributes:
        spec: the network's spec (what the reward artefact is rebuilt from).
        network: GAIL's ``make_discriminator`` or AIRL's ``AIRLRewardNet``, reading ``observation_dac``.
        reward: the :class:`LearnedReward` the replay applies to every sampled batch (logit or ``f``).
        loss: the discriminator loss (replay vs demos, gradient penalty on real states).
        optim: its Adam optimiser.
        update: the :class:`DiscriminatorUpdate` the trainer calls.
        generator: the generator the loss draws its expert rows with (checkpointed).
    """

    spec: dict[str, Any]
    network: torch.nn.Module
    reward: LearnedReward
    loss: LossModule
    optim: torch.optim.Optimizer
    update: DiscriminatorUpdate
    generator: torch.Generator


def make_dac_discriminator(
    rm: DACDiscriminatorConfig,
    *,
    gamma: float,
    obs_dim: int,
    action_dim: int | None,
    actor: ProbabilisticTensorDictSequential,
    expert: TensorDictBase,
    seed: int,
    num_discrete_actions: int | None = None,
    device: torch.device | str | None = None,
) -> DACDiscriminator:
    """GAIL's discriminator (``rm.kind="gail"``, the DAC paper) or AIRL's ``f = g + γh(s') − h(s)`` on
    ``[observation_norm, absorbing]``, the reward the learner is trained on (GAIL: ``rm.reward_form``, the logit
    ``log D − log(1 − D)`` by default; AIRL: ``f``), its loss over replay rows and the ``expert`` rows (gradient
    penalty on real states only; AIRL's ``log π`` from the live ``actor``, 0 in the absorbing state) and update.
    The loss draws with a generator seeded ``seed + 1``.

    ``action_dim`` and ``num_discrete_actions`` are
    :func:`~torchrl_irl.trainers.builders.reward_model_action_args`'s, as in the GAIL and AIRL recipes: a one-hot
    discrete action is read as its vector (``action_dim`` = the number of actions), an integer-coded one is one-hot
    encoded inside the network. With a discrete ``actor`` (``softmax(Q/α)``,
    :func:`~torchrl_irl.trainers.offpolicy.soft_q_actor`) AIRL's ``log π(a|s)`` is ``log_softmax(Q(s, ·)/α)`` at
    the chosen action.

    Raises:
        ValueError: ``reward_form`` other than ``logit`` with AIRL's discriminator.
    """
    airl = rm.kind == "airl"
    if airl and rm.reward_form != "logit":
        raise ValueError(
            f"reward_form={rm.reward_form!r}: the forms of reward_form are GAIL's; with discriminator=airl SAC's "
            "reward is AIRL's f (torchrl_irl.trainers.dac). Leave reward_form at its default (logit)."
        )
    if airl:
        g_h = {"g_hidden_sizes": list(rm.g_hidden_sizes), "h_hidden_sizes": list(rm.h_hidden_sizes)}
        net = {"discount": gamma, "state_only": rm.state_only, **g_h}
    else:
        net = {"inputs": rm.inputs, "hidden_sizes": list(rm.hidden_sizes)}
    name = "AIRLRewardNet" if airl else "make_discriminator"
    if num_discrete_actions is not None:
        net["num_discrete_actions"] = int(num_discrete_actions)
    spec = reward_network_spec(name, obs_dim + 1, action_dim, observation_key=DAC_OBS_KEY, **net)
    network = to_device(build_reward_network(spec), device)

    # the learned reward, applied to every sampled batch (DAC: the logit log D - log(1 - D); AIRL: f)
    form, in_key = ("f", LOGITS_KEY) if not airl and rm.reward_form == "logit" else (rm.reward_form, None)
    form = "f" if airl else form
    reward = to_device(LearnedReward(network, form=form, in_key=in_key, normalize="none"), device)

    generator = torch.Generator().manual_seed(seed + 1)
    common = {
        "expert_batch_size": rm.batch_size,
        "agent_batch_size": None,  # the replay sample is already uniform
        "gradient_penalty_coeff": rm.gradient_penalty_coeff,
        "entropy_coeff": rm.entropy_coeff,
        "generator": generator,
        "penalty_skip_key": ABSORBING_KEY,  # the absorbing rows and the indicator stay out of the penalty
        "penalty_indicator_key": DAC_OBS_KEY,
    }
    if airl:  # log π of the live actor, recomputed per batch on both sides; 0 in the absorbing state
        eps = rm.action_bound_eps
        loss = AIRLDiscriminatorLoss(network, actor, action_bound_eps=eps, no_policy_key=ABSORBING_KEY, **common)
    else:
        loss = GAILDiscriminatorLoss(network, **common)
    to_device(loss, device)
    optim = torch.optim.Adam(loss.parameters(), lr=rm.lr)
    update = DiscriminatorUpdate(loss, optim, expert=expert, num_updates=1)
    return DACDiscriminator(spec, network, reward, loss, optim, update, generator)


def make_sac_update(
    sac: SACConfig,
    actor: ProbabilisticTensorDictSequential,
    qvalue: Any,
    action_spec: TensorSpec,
    replay: Any,
    *,
    device: torch.device | str | None = None,
) -> tuple[SACLoss, torch.optim.Optimizer, SACUpdate]:
    """TorchRL's ``SACLoss`` (twin Q, learned temperature from ``sac.alpha_init``, per-row losses so absorbing rows
    are masked out of the actor loss), one Adam over it, ``SoftUpdate(tau)`` and the :class:`SACUpdate` step that
    samples ``replay`` (the written-out tensor path with ``sac.sac_fast_path``)."""
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=sac.alpha_init,
        action_spec=action_spec,
        reduction="none",  # per-row losses: absorbing rows are masked out of the actor loss
        scalar_output_mode="exclude",
    )
    loss.make_value_estimator(gamma=sac.gamma)
    to_device(loss, device)  # log-alpha, target entropy, the target networks and the estimator's buffers
    optim = torch.optim.Adam(loss.parameters(), lr=sac.lr)
    update = SACUpdate(loss, optim, SoftUpdate(loss, tau=sac.tau), replay, fast_path=sac.sac_fast_path)
    return loss, optim, update
