"""Off-policy adversarial imitation (DAC, Kostrikov et al. 2019, arXiv:1809.02925): the loop and its parts.

One iteration, data flowing one way::

    lean collector ──frames_per_batch──▶ dac_transitions (absorbing entries) ──▶ agent replay (no reward stored)
                                                                                     │ uniform samples
         expert rows (same transform) ──▶ discriminator step  ◀── agent side ────────┤
                                                                                     ▼ priced by the live D
                                     SACLoss | SoftQLoss step (+ SoftUpdate) ◀── ("next","reward")

The learner follows the action space: continuous actions train TorchRL's SAC
(:class:`~torchrl_irl.trainers.updates_sac.SACUpdate`), discrete ones soft Q-learning -- the learner SQIL uses on
discrete actions (:class:`~torchrl_irl.trainers.offpolicy.SoftQUpdate` over
:class:`~torchrl_irl.objectives.soft_q.SoftQLoss`, acting with ``softmax(Q/α)``, α fixed:
:func:`~torchrl_irl.trainers.offpolicy.soft_q_actor`). Either way the reward in its target is the discriminator's,
written on each sampled batch; the discriminator reads a discrete action as its one-hot vector, as in the GAIL and
AIRL recipes, and the absorbing state's self-loop stores the all-zero action (the soft-Q target's ``V(s_a)`` is
its one value ``Q(s_a, 0)``, no choice, no entropy).

The first ``init_random_frames`` frames are collected with uniform random actions, then with the learned policy;
after the warm-up each batch of ``n`` frames buys ``n · utd_ratio`` learner steps (counted from the warm-up's end,
so a resumed run takes exactly the same steps; the state's counter is ``sac_steps`` for both learners), with one
discriminator step every ``discriminator_every`` learner steps, before it. The discriminator never sees the env
reward (the demos' is removed when they are prepared); the learner never sees a stored reward.

A finished run (and every checkpoint) exports its learned reward to ``<run dir>/reward``
(:mod:`torchrl_irl.rewards.artefact`, :class:`DACRewardExport`), the artefact the GAIL / AIRL recipes write:
:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` and ``recipes/reward_transfer`` load it, reading raw
observations and the raw action (a discrete one as the env gives it, one-hot; the normaliser and the absorbing
indicator are rebuilt inside).

``discriminator=airl`` (Fu, Luo & Levine 2018, arXiv:1710.11248): ``D = exp f / (exp f + π(a|s))`` with
``f = g(s[,a]) + γ·h(s') − h(s)`` (:class:`~torchrl_irl.rewards.networks.AIRLRewardNet` on ``observation_dac``,
γ = ``gamma``). ``log π(a|s)`` is the *live* policy's -- SAC's tanh-Gaussian, or on discrete actions
``log_softmax(Q(s, ·)/α)`` at the chosen action -- recomputed by
:class:`~torchrl_irl.objectives.airl.AIRLDiscriminatorLoss` for every discriminator batch -- the replay sample
and the expert rows alike -- never stored at collection. The absorbing state ``s_a`` is a state of the reward
network like any other: the transition into it is priced ``g(s,a) + γ·h(s_a) − h(s)`` (``terminated`` is cleared,
the episode goes on in ``s_a``) and the self-loop ``g(s_a, 0) − (1 − γ)·h(s_a)``; the policy makes no decision in
``s_a`` (its one action has probability 1), so ``log π := 0`` on absorbing rows and their logit is ``f``.

The learner's reward under AIRL is ``f`` alone, not ``f − log π``: AIRL's policy objective is
``E[Σ γᵗ (log D − log(1 − D))] = E[Σ γᵗ (f − log π)]``, i.e. ``f`` under maximum-entropy RL with temperature 1
(Fu et al. 2018, §4-5), and both learners already are that RL -- SAC's soft Q-target and actor loss add
``−α log π`` for every step, soft Q-learning's target is the soft value ``α logsumexp Q/α``. Feeding them
``f − log π`` would count the entropy twice (temperature 1 + α). With SAC's α learned (``alpha_init``, TorchRL's
target entropy) the temperature is tuned rather than fixed at 1; soft Q-learning's is ``soft_q_alpha``.

Why a recipe of its own rather than ``policy_optimizer=sac`` in the GAIL/AIRL recipes: the on-policy loop relabels
each collected batch once and runs GAE; here nothing is relabelled at collection, the reward is computed per
sampled batch, the critic is a twin Q with targets, the discriminator's agent side is the replay, and terminations
become absorbing *transitions* rather than the closed-form correction of
:class:`~torchrl_irl.rewards.absorbing.AbsorbingState`. Sharing one config would leave a dozen keys of each
optimiser dead under the other.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from torchrl.data import ReplayBuffer

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.devices import check_on_device
from torchrl_irl.envs import ObsNormStats
from torchrl_irl.rewards.artefact import REWARD_DIR, export_reward
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState
from torchrl_irl.trainers.dac_data import DAC_OBS_KEY
from torchrl_irl.trainers.offpolicy import OffPolicyTrainer, SoftQUpdate
from torchrl_irl.trainers.updates import DiscriminatorUpdate
from torchrl_irl.trainers.updates_sac import SACUpdate

logger = logging.getLogger(__name__)

__all__ = [
    "DACRewardExport",
    "DACState",
    "DACTrainer",
    "StopAtScore",
    "check_same_obs_norm",
    "dac_reward_description",
    "dac_reward_probe",
]


@dataclass
class DACRewardExport:
    """The learned reward of a DAC run and what its artefact (``<run dir>/reward``) is written with (:meth:`write`).

    Attributes:
        reward: the replay's pricing transform (the live discriminator, the form the learner is trained on).
        network_spec: the :func:`~torchrl_irl.rewards.artefact.reward_network_spec` the network was built from.
        description: one line saying what the reward is.
        probe: raw demo transitions (:func:`dac_reward_probe`) stored with the values the trained reward gives them.
        refused_forms: ``{form: why}`` that ``LearnedReward.from_run`` refuses for this artefact.
    """

    reward: LearnedReward
    network_spec: dict[str, Any]
    description: str
    probe: TensorDictBase
    refused_forms: dict[str, str] = field(default_factory=dict)

    def write(self, run_dir: Path, frames: int, *, obs_norm: ObsNormStats, env_id: str, absorbing: bool) -> None:
        """Export the reward as it is after ``frames`` env steps to ``run_dir/reward`` (replacing the last one)."""
        export_reward(
            Path(run_dir) / REWARD_DIR,
            self.reward,
            network_spec=self.network_spec,
            description=f"{self.description}; {frames} env steps",
            obs_norm=obs_norm,
            probe=self.probe,
            env_id=env_id,
            frames=frames,
            absorbing_key=DAC_OBS_KEY,
            absorbing_on_termination=absorbing,
            refused_forms=self.refused_forms,
        )


def dac_reward_probe(demos: TensorDictBase, num: int = 64) -> TensorDict:
    """``num`` demo transitions spread over the set, with the raw keys an exported DAC reward reads (observation,
    action, ``next`` observation and flags), on the CPU."""
    idx = torch.linspace(0, demos.shape[0] - 1, min(num, demos.shape[0])).long()
    keys = ["observation", "action", *(("next", k) for k in ("observation", "terminated", "truncated", "done"))]
    return demos[idx].select(*keys, strict=False).clone().cpu()


def dac_reward_description(
    discriminator: str,
    env_id: str,
    seed: int,
    state_only: bool,
    inputs: str,
    reward_form: str,
    learner: str = "SAC",
) -> tuple[str, dict[str, str]]:
    """The artefact's one-line description and the forms ``LearnedReward.from_run`` refuses for it.

    ``discriminator="airl"``: the ``learner`` (``"SAC"`` or ``"soft Q-learning"``) was trained on AIRL's ``f``, so
    the form ``airl`` (``f − log π``) is refused (it would count the policy's entropy twice); ``inputs`` and
    ``reward_form`` are GAIL's.
    """
    if discriminator == "airl":
        g_of = "s" if state_only else "s,a"
        described = (
            f"DAC-AIRL reward f = g({g_of}) + γh(s') − h(s) on {env_id}, {learner} trained on f (form 'g' is the "
            f"transferable part), seed {seed}"
        )
        refused = {
            "airl": f"this DAC run trained {learner} on AIRL's f ({learner} adds its own −α log π); f − log π would "
            "count the "
            "policy's entropy twice. Use form 'f' (the training reward) or 'g' (the transferable part), with "
            "entropy_alpha > 0 in recipes/reward_transfer for MaxEnt RL."
        }
        return described, refused
    described = f"DAC reward (GAIL discriminator, {inputs}, form {reward_form}) on {env_id}, {learner}, seed {seed}"
    return described, {}


def check_same_obs_norm(restored: ObsNormStats, current: ObsNormStats) -> None:
    """A resumed run's normaliser (``restored`` from the checkpoint) must be the one fitted on the demos now.

    Raises:
        ValueError: the statistics differ (the demos selected now are not the run's).
    """
    if not (torch.equal(restored.loc, current.loc) and torch.equal(restored.scale, current.scale)):
        raise ValueError(
            "resume: the checkpoint's observation statistics differ from those of the demos selected now "
            "(env, num_demos, subsample_every or demo_root changed?); resume with the same settings."
        )


@dataclass
class DACState(TrainerState):
    """Counters of a DAC run (checkpointed); ``step`` counts env frames (also :attr:`frames`)."""

    batches: int = 0
    sac_steps: int = 0
    discriminator_steps: int = 0
    absorbing_entries: int = 0
    saw_termination: bool = False

    @property
    def frames(self) -> int:
        return self.step

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "step" not in state and "frames" in state:  # a checkpoint written before the trainer protocol
            state = {**state, "step": state["frames"]}
        super().load_state_dict(state)
        for name in ("batches", "sac_steps", "discriminator_steps", "absorbing_entries"):
            setattr(self, name, int(getattr(self, name)))
        self.wall_time_s, self.saw_termination = float(self.wall_time_s), bool(self.saw_termination)


class StopAtScore:
    """Callback: stop once the last ``patience`` evaluations all reached ``score`` (expert-normalised).

    Read from the trainer's evaluation curve, so a resumed run that had already reached it stops at once
    (:meth:`on_start`). Needs an evaluation hook with an interval (:class:`DACTrainer` checks).
    """

    reason = "stop_at_score"

    def __init__(self, score: float, patience: int = 2) -> None:
        if patience < 1:
            raise ValueError(f"stop_patience: expected >= 1, got {patience}.")
        self.score, self.patience = float(score), int(patience)

    def reached(self, eval_curve: list) -> bool:
        last = eval_curve[-self.patience :]
        return len(last) == self.patience and all(row[2] >= self.score for row in last)

    def on_start(self, trainer: Trainer) -> bool:
        return self.reached(trainer.state.eval_curve)

    def on_step(self, trainer: Trainer, step: int, metrics: dict[str, float]) -> bool:
        if not self.reached(trainer.state.eval_curve):
            return False
        logger.info(
            "dac: the last %d evaluations reached %.2f: stopping at %d env steps", self.patience, self.score, step
        )
        return True


class DACTrainer(OffPolicyTrainer):
    """Collect → replay → (discriminator step on replay vs demos → learner step on a freshly priced replay batch)×k.

    The loop is :class:`~torchrl_irl.trainers.offpolicy.OffPolicyTrainer`'s; an update round here is one learner
    step (SAC, or soft Q-learning on discrete actions), after a discriminator step every ``discriminator_every``
    learner steps.

    Why 15 parameters: a trainer is built from its parts, each passed by keyword so the recipe shows what the loop uses.

    The constructor takes its parts and settings as keyword arguments (14 of them: the parts are distinct objects
    and the settings distinct numbers; grouping them would only hide what the loop uses).

    Args:
        collector: a :class:`~torchrl_irl.collectors.GymVectorCollector` running ``actor`` (its ``actor`` is
            switched between the warm-up policy and ``actor`` by the trainer); its ``total_frames`` is the budget.

    Keyword Args:
        replay: the agent replay (:func:`~torchrl_irl.trainers.dac_data.make_agent_replay`).
        discriminator_update: a :class:`~torchrl_irl.trainers.updates.DiscriminatorUpdate` holding the expert rows
            (``num_updates=1``), called with one replay sample of ``discriminator_batch_size`` rows per step.
        sac_update: the learner's step over the same replay: a :class:`~torchrl_irl.trainers.updates_sac.SACUpdate`
            or, on discrete actions, a :class:`~torchrl_irl.trainers.offpolicy.SoftQUpdate`.
        actor: the learned policy; ``warmup_actor`` collects the first ``init_random_frames`` frames.
        absorbing: complete terminations with the absorbing state (:mod:`~torchrl_irl.trainers.dac_data`).
        allow_variable_horizon: without ``absorbing``, accept terminations (else the first one raises).
        utd_ratio: learner steps per collected frame after the warm-up.
        discriminator_every: one discriminator step every this many learner steps.
        discriminator_batch_size: agent rows per discriminator step.
        device: the learner's device (``None`` or the CPU: nothing moves). The collector's batches come back to the
            CPU, where the replay lives; each sampled batch goes to the device as the replay's transform (a
            :class:`~torchrl_irl.rewards.transform.LearnedReward` on the device) prices it; the first one is checked
            to find every part there (:func:`~torchrl_irl.devices.check_on_device`).
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer` (a step is one collected batch; the counter is
            env frames). Callbacks such as :class:`StopAtScore` end the run before the budget.
    """

    desc = "dac"

    def __init__(
        self,
        collector: GymVectorCollector,
        *,
        replay: ReplayBuffer,
        discriminator_update: DiscriminatorUpdate,
        sac_update: SACUpdate | SoftQUpdate,
        actor: ProbabilisticTensorDictSequential,
        warmup_actor: ProbabilisticTensorDictSequential,
        init_random_frames: int,
        utd_ratio: float,
        discriminator_every: int,
        discriminator_batch_size: int,
        absorbing: bool,
        allow_variable_horizon: bool = False,
        device: torch.device | str | None = None,
        hooks: TrainerHooks | None = None,
        state: DACState | None = None,
    ) -> None:
        for cb in hooks.callbacks if hooks is not None else ():
            if isinstance(cb, StopAtScore) and (hooks.evaluate is None or not hooks.eval_interval):
                raise ValueError(
                    f"stop_at_score={cb.score} needs an evaluation (hooks.evaluate and hooks.eval_interval), got "
                    f"eval_interval={hooks.eval_interval}."
                )
        if utd_ratio <= 0 or discriminator_every < 1 or init_random_frames < 0:
            raise ValueError(
                f"utd_ratio > 0, discriminator_every >= 1 and init_random_frames >= 0 expected, got {utd_ratio}, "
                f"{discriminator_every}, {init_random_frames}."
            )
        super().__init__(
            collector,
            replay=replay,
            actor=actor,
            warmup_actor=warmup_actor,
            init_random_frames=init_random_frames,
            utd_ratio=utd_ratio,
            absorbing=absorbing,
            allow_variable_horizon=allow_variable_horizon,
            hooks=hooks,
            state=state if state is not None else DACState(),
        )
        self.discriminator_update = discriminator_update
        self.sac_update = sac_update
        self.discriminator_every = int(discriminator_every)
        self.discriminator_batch_size = int(discriminator_batch_size)
        self.device = None if device is None or torch.device(device).type == "cpu" else torch.device(device)
        self._device_checked = False

    def _updates(self, todo: int) -> dict[str, float]:
        st = self.state
        disc: dict[str, float] = {}
        sac: list[dict[str, torch.Tensor]] = []
        for _ in range(todo):
            if st.sac_steps % self.discriminator_every == 0:
                agent = self.replay.sample(self.discriminator_batch_size)
                if self.device is not None and not self._device_checked:
                    check_on_device(
                        self.device,
                        batch=agent,
                        discriminator_loss=self.discriminator_update.loss,
                        expert=self.discriminator_update.expert,
                        sac_loss=self.sac_update.loss,
                    )
                    self._device_checked = True
                disc = self.discriminator_update(agent)
                st.discriminator_steps += 1
            sac.append(self.sac_update())
            st.sac_steps += 1
        out = dict(disc)
        if sac:
            out.update({k: float(torch.stack([m[k] for m in sac]).mean()) for k in sac[0]})
        return out

    def _updates_taken(self) -> int:
        return self.state.sac_steps

    def _replay_metrics(self) -> dict[str, float]:
        return {"replay/size": float(len(self.replay))}

    def _counters(self) -> dict[str, float]:
        return {"perf/sac_steps": float(self.state.sac_steps)}
