"""The DAgger loop: collect with the β-mixture, label with the expert, aggregate, retrain by BC, keep the best.

Ross, Gordon & Bagnell (2011), "A Reduction of Imitation Learning and Structured Prediction to No-Regret Online
Learning", arXiv:1011.0686, Algorithm 3.1::

    D ← D_0 (initial demos);  π̂_1 ← BC on D_0                      (round 0)
    for i = 1 .. N:
        π_i = β_i π* + (1 − β_i) π̂_i                                (MixturePolicy, per step)
        sample frames_per_round steps with π_i                       (TorchRL Collector)
        D_i = {(s, π*(s))}                                           (ExpertRelabel, collector postproc)
        D ← D ∪ D_i                                                  (AggregatedDataset, round recorded)
        π̂_{i+1} ← BC on D                                           (BCFit: BCTrainer on D)
    return the best π̂ on validation                                  (PolicyArchive + validate)

The policy trained after round ``i`` is stored under ``i`` (so round 0 is plain BC on the initial demos, the
baseline DAgger must beat). Everything is checkpointable at round boundaries.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import ExplorationType, set_exploration_type
from tqdm import tqdm

from torchrl_irl.dagger.aggregate import AggregatedDataset
from torchrl_irl.dagger.mixture import EXPERT_ACTED_KEY, MixturePolicy
from torchrl_irl.dagger.schedules import BetaSchedule
from torchrl_irl.devices import module_device, to_device
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult
from torchrl_irl.trainers.dagger_parts import (  # noqa: F401 - the parts, importable from here too
    DAGGER_COLLECTORS,
    BCFit,
    PolicyArchive,
    RoundLog,
    RoundRollouts,
    SavePolicies,
    _multisync_rollouts,
    agreement_rate,
    round_history,
    validate_policy,
)

logger = logging.getLogger(__name__)

__all__ = [
    "DAGGER_COLLECTORS",
    "BCFit",
    "DAggerState",
    "DAggerTrainer",
    "PolicyArchive",
    "RoundLog",
    "RoundRollouts",
    "SavePolicies",
    "agreement_rate",
    "round_history",
    "validate_policy",
]


@dataclass
class DAggerState(TrainerState):
    """Progress of a DAgger run (checkpointed at round boundaries).

    Attributes:
        round: last completed round (``-1``: nothing yet; ``0``: the initial BC fit).
        labelled_steps: expert labels in the dataset (initial demo transitions + every round's frames).
        best_round: round of the best policy on validation so far.
        best_score: its validation score (higher is better).
        history: one metrics dict per completed round.

    ``step`` (from :class:`~torchrl_irl.trainers.base.TrainerState`) counts completed rounds, round 0 included.
    """

    round: int = -1
    labelled_steps: int = 0
    best_round: int = -1
    best_score: float = -math.inf
    history: list[dict] = field(default_factory=list)

    def state_dict(self) -> dict:
        out = super().state_dict()
        out["history"] = [dict(h) for h in self.history]
        return out

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.round, self.labelled_steps, self.best_round = (
            int(self.round),
            int(self.labelled_steps),
            int(self.best_round),
        )
        self.best_score = float(self.best_score)
        self.history = [dict(h) for h in self.history]
        if "step" not in state:  # written before DAggerState counted steps: one per completed round
            self.step = self.round + 1


def _check_shared(loss: BehaviorCloningLoss, mixture: MixturePolicy) -> None:
    trained = {p.data_ptr() for p in loss.actor_network_params.values(True, True)}
    acting = {p.data_ptr() for p in mixture.learner.parameters()}
    if not trained or not acting or not acting <= trained:
        raise ValueError(
            "mixture.learner must be the actor trained by the loss (BehaviorCloningLoss(actor) and "
            "MixturePolicy(expert, actor)); got modules that do not share parameters, so the collecting policy "
            "would never improve."
        )


def _resolve_point_label_loss(loss: BehaviorCloningLoss, dataset: AggregatedDataset) -> None:
    """Train continuous actions by MSE on the deterministic action: DAgger's labels are points, ``π*(s)``.

    Every label is the expert's deterministic action (ExpertRelabel's default; the shipped demos are deterministic
    rollouts too), so the Gaussian/TanhNormal likelihood of the labels has no finite optimum: ``σ → 0``, the
    gradient on the mean grows as ``1/σ²`` and the last iterate of each round jumps between a fit and a miss
    (measured on one InvertedPendulum-v5 demo: the action MSE of the NLL fit swings 2e-4 ↔ 0.1 ↔ 0.27 from one
    few-hundred-step stretch to the next, so whichever round ends on a swing validates at a return of 12-20 instead
    of 1000). The deterministic action (what the mixture and the validation run) fitted by MSE has a finite
    optimum, the expert's action, and is stable from round to round. ``loss_type="auto"`` resolves to ``"mse"``
    here for bounded continuous actions; an explicit ``"nll"`` is kept, with a warning.
    """
    if not len(dataset) or loss._low is None:  # discrete (or unbounded) actions keep their loss
        return
    labels = dataset.as_tensordict()[dataset.label_key]
    if not labels.is_floating_point() or loss._resolve_type(labels) != "nll":
        return
    if loss.loss_type == "auto":
        loss.loss_type = "mse"
        logger.info(
            "DAgger: loss_type='auto' on continuous expert labels: fitting the deterministic action by MSE "
            "(the NLL of point labels drives the scale to 0 and the fit oscillates from round to round)."
        )
    else:
        logger.warning(
            "DAgger: loss_type='nll' on DAgger's deterministic expert labels: the likelihood has no finite "
            "optimum (scale -> 0), so the fit oscillates and a round can end on a miss. Use loss_type='auto' or "
            "'mse'."
        )


class DAggerTrainer(Trainer):
    """DAgger from ``state.round + 1`` to ``num_rounds`` (round 0 = BC on the dataset's initial demos).

    Why 14 parameters: a trainer is built from its parts, each passed by keyword so the recipe shows what the loop uses.

    Each round ``i >= 1``: ``mixture.beta = schedule(i)``, ``rollouts(mixture, i)`` (labelled by the expert),
    ``dataset.add(...)``, ``fit(num_steps_per_round, i)``; then the new policy goes to ``archive`` under ``i``,
    ``validate(actor)`` scores it (its ``selection_key``, higher is better; ties go to the later round, trained on
    more labels), and the hooks run (``hooks.log`` once per round with the round's metrics, ``hooks.checkpoint``
    at step ``i + 1``). A step is one round (``state.step``: rounds completed, round 0 included); the validation
    return and normalised score make the evaluation curve.

    The constructor takes DAgger's parts as keyword arguments (14, more than the house ~10): each is a separate
    piece of Algorithm 3.1 that a caller swaps on its own (schedule, rollouts, fit, validation, selection).

    Args:
        fit: the BC fit on the aggregated dataset (a :class:`BCFit`; its loss's actor is the mixture's learner).
        dataset: holds the initial demos as round 0 (``dataset.add(demos, round_index=0, label_from="action")``).
        mixture: ``MixturePolicy(expert, learner)`` with the learner trained by ``fit``.
        rollouts: one round's labelled rollouts (a :class:`RoundRollouts`).
        schedule: β_i.

    Keyword Args:
        num_rounds: DAgger rounds after the initial fit.
        num_steps_initial: BC gradient steps of round 0.
        num_steps_per_round: BC gradient steps after each round's aggregation.
        archive: every round's policy (restored in place on resume).
        validate: ``validate(actor) -> metrics``, e.g. :func:`validate_policy` bound to a validation env.
        selection_key: the validation metric maximised. Default ``"return"``.
        agreement_fn: ``(learner_action, expert_action) -> rate``, for the agreement on collected states.
        hooks: logging, checkpoints, callbacks (:class:`SavePolicies`), progress bar.
        state: progress (a :class:`DAggerState`; restored in place on resume, the trainer being the ``state``
            checkpoint component).

    With ``loss_type="auto"`` and bounded continuous actions, the loss is switched to ``"mse"`` on the
    deterministic action (the labels are points, whose likelihood has no finite optimum; see
    ``_resolve_point_label_loss``). The learner may live on another device than the envs (a GPU): it collects
    through a CPU copy of itself (its weights do not change during a round).

    Metrics per round (logged, kept in ``state.history``): ``dagger/beta``, ``dagger/dataset_size``,
    ``dagger/labelled_steps``, ``dagger/expert_acted_fraction`` (share of the round's steps the expert executed),
    ``dagger/agreement_collected`` (π̂_i, the policy that collected, against the expert on the round's states),
    ``train/loss_bc``, ``dagger/round``, ``dagger/best_round`` and ``validation/<k>`` for every metric of
    ``validate`` (for :func:`validate_policy`: return, normalised score, agreement on the new policy's own
    states, action MSE).
    """

    unit = "rounds"

    def __init__(
        self,
        fit: BCFit,
        dataset: AggregatedDataset,
        mixture: MixturePolicy,
        rollouts: Callable[[MixturePolicy, int], TensorDictBase],
        schedule: BetaSchedule,
        *,
        num_rounds: int,
        num_steps_initial: int,
        num_steps_per_round: int,
        archive: PolicyArchive,
        validate: Callable[[TensorDictModuleBase], dict[str, float]],
        selection_key: str = "return",
        agreement_fn: Callable[[torch.Tensor, torch.Tensor], float] | None = None,
        hooks: TrainerHooks | None = None,
        state: DAggerState | None = None,
    ) -> None:
        super().__init__(hooks=hooks, state=state if state is not None else DAggerState())
        if num_rounds < 0:
            raise ValueError(f"num_rounds: expected >= 0, got {num_rounds}.")
        _check_shared(fit.loss, mixture)
        self.fit, self.dataset, self.mixture, self.rollouts, self.schedule = fit, dataset, mixture, rollouts, schedule
        self.num_rounds, self.num_steps_initial, self.num_steps_per_round = (
            num_rounds,
            num_steps_initial,
            num_steps_per_round,
        )
        self.archive, self.validate, self.selection_key, self.agreement_fn = (
            archive,
            validate,
            selection_key,
            agreement_fn,
        )
        if archive.initial is None:
            archive.initial = PolicyArchive._copy(fit.loss.actor_network)
        fit.initial = archive.initial

    def train(self) -> TrainResult:
        """Run the remaining rounds; ``state.best_round`` names the policy to use (``archive.load_into``)."""
        st, actor = self.state, self.fit.loss.actor_network
        _resolve_point_label_loss(self.fit.loss, self.dataset)
        self.fit.initial = self.archive.initial  # restored in place on resume
        pbar = tqdm(
            total=self.num_rounds + 1, initial=st.round + 1, desc="dagger rounds", disable=not self.hooks.progress
        )
        stop = False
        if st.round < 0:
            st.labelled_steps = len(self.dataset)
            metrics = self.fit(self.num_steps_initial, 0)
            metrics["dagger/beta"] = 1.0  # the initial demos are the expert's own
            stop = self._finish_round(0, metrics)
            pbar.update(1)
        for i in range(st.round + 1, self.num_rounds + 1):
            if stop:
                break
            beta = self.schedule(i)
            self.mixture.beta = beta
            data = self.rollouts(self.mixture, i)
            metrics = {
                "dagger/beta": beta,
                "dagger/expert_acted_fraction": float(data[EXPERT_ACTED_KEY].float().mean()),
            }
            if self.agreement_fn is not None:
                with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                    device = module_device(actor)
                    learner_action = actor(to_device(data.select(*actor.in_keys).copy(), device))["action"].cpu()
                metrics["dagger/agreement_collected"] = self.agreement_fn(learner_action, data[self.dataset.label_key])
            self.dataset.add(data, round_index=i)
            st.labelled_steps += data.shape[0]
            metrics.update(self.fit(self.num_steps_per_round, i))
            stop = self._finish_round(i, metrics)
            pbar.set_postfix(beta=f"{beta:.2f}", best=st.best_round, refresh=False)
            pbar.update(1)
        pbar.close()
        return self.finish(best_round=st.best_round, best_score=st.best_score)

    def _finish_round(self, round_index: int, metrics: dict[str, float]) -> bool:
        st, actor = self.state, self.fit.loss.actor_network
        self.archive.add(round_index, actor)
        val = self.validate(actor)
        if self.selection_key not in val:
            raise KeyError(f"selection_key {self.selection_key!r} not in the validation metrics {sorted(val)}.")
        score = float(val[self.selection_key])
        if score >= st.best_score:  # ties go to the later round: same score, more (and more on-policy) labels
            st.best_score, st.best_round = score, round_index
        metrics.update({f"validation/{k}": v for k, v in val.items()})
        metrics.update(
            {
                "dagger/round": round_index,
                "dagger/dataset_size": len(self.dataset),
                "dagger/labelled_steps": st.labelled_steps,
                "dagger/best_round": st.best_round,
            }
        )
        previous = st.step
        st.round, st.step = round_index, round_index + 1
        st.history.append({k: float(v) for k, v in metrics.items()})
        st.eval_curve.append(
            [st.step, float(val.get("return", math.nan)), float(val.get("normalized_score", math.nan))]
        )
        self._evaluated_at = st.step
        logger.info(
            "round %d: β=%.2f, dataset %d, return %.1f, agreement %.2f",
            round_index,
            metrics.get("dagger/beta", 1.0),
            len(self.dataset),
            val.get("return", math.nan),
            val.get("agreement", math.nan),
        )
        return self.end_step(previous, metrics)
