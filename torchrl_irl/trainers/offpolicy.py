"""The off-policy learners on a replay and the loop DAC and SQIL share.

The learners: TorchRL's SAC (continuous actions, :func:`make_sac_learner`) and soft Q-learning (discrete,
:func:`make_soft_q_learner`: :class:`SoftQUpdate` over :class:`~torchrl_irl.objectives.soft_q.SoftQLoss`, acting
with ``softmax(Q/α)``, :func:`soft_q_actor`). Each builder returns ``(actor, update, parts)``: the policy the
collector runs, the update a trainer calls once per step (it samples the replay itself) and the components to
checkpoint, by name. Both learners read the replay rows of :func:`~torchrl_irl.trainers.dac_data.dac_transitions`:
the policy ``observation_norm``, the critic ``observation_dac`` (the absorbing indicator appended), so terminations
can be absorbing transitions.

The loop (:class:`OffPolicyTrainer`): collect one batch (uniform random actions for the first
``init_random_frames`` frames, then the learned policy) → store it in the replay as
:func:`~torchrl_irl.trainers.dac_data.dac_transitions` rows → take the updates the frames have bought
(``⌊(frames − init_random_frames) · utd_ratio⌋`` in all, counted from the warm-up's end, so a resumed run takes
exactly the same steps) → evaluation, logging, checkpoint and callbacks (:meth:`~torchrl_irl.trainers.base.Trainer.end_step`).
What an update round is belongs to each algorithm (:meth:`OffPolicyTrainer._updates`): DAC's discriminator and SAC
steps (:class:`~torchrl_irl.trainers.dac.DACTrainer`), SQIL's one learner
(:class:`~torchrl_irl.trainers.sqil.SQILTrainer`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.objectives import SACLoss, SoftUpdate
from tqdm import tqdm

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.devices import to_device
from torchrl_irl.envs import NORM_KEY
from torchrl_irl.modules import TensorActor
from torchrl_irl.networks import is_discrete, make_actor, make_discrete_qvalue, probabilistic_actor
from torchrl_irl.objectives.soft_q import SoftQLoss
from torchrl_irl.trainers.adversarial import check_fixed_horizon
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult
from torchrl_irl.trainers.dac_data import ABSORBING_KEY, DAC_OBS_KEY, dac_transitions, make_dac_qvalue
from torchrl_irl.trainers.updates import NonFiniteGuard
from torchrl_irl.trainers.updates_sac import SACUpdate

__all__ = [
    "OffPolicyTrainer",
    "SoftQLogits",
    "SoftQUpdate",
    "make_sac_learner",
    "make_soft_q_learner",
    "make_soft_q_qvalue",
    "make_soft_q_update",
    "soft_q_actor",
]


class SoftQLogits(nn.Module):
    """``Q([observation_norm, 0], ·) / α``: the soft-Q policy's logits on real states, from the absorbing-aware
    Q-network of :func:`soft_q_actor` (the indicator feature is appended as 0: a policy only acts in real states)."""

    def __init__(self, q_net: nn.Module, alpha: float, *, absorbing_feature: bool = True) -> None:
        super().__init__()
        if not alpha > 0:
            raise ValueError(f"alpha: the soft-Q temperature must be > 0, got {alpha}.")
        self.q_net, self.alpha, self.absorbing_feature = q_net, float(alpha), bool(absorbing_feature)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if self.absorbing_feature:
            observation = torch.cat([observation, observation.new_zeros(*observation.shape[:-1], 1)], -1)
        return self.q_net(observation) / self.alpha


def soft_q_actor(
    qvalue: TensorDictModule, action_spec: TensorSpec, *, alpha: float, in_key: str = NORM_KEY
) -> ProbabilisticTensorDictSequential:
    """``π(a|s) = softmax(Q(s, ·)/α)`` over ``qvalue``'s own weights (no copy), reading ``in_key``: the actor the
    lean collector runs and the evaluator scores (deterministic: ``argmax Q``).

    ``qvalue`` reads :data:`~torchrl_irl.trainers.dac_data.DAC_OBS_KEY` (``[observation_norm, indicator]``); the
    actor reads ``observation_norm`` and appends the 0 indicator (:class:`SoftQLogits`).
    """
    logits = SoftQLogits(qvalue.module, alpha)
    return probabilistic_actor(TensorDictModule(logits, in_keys=[in_key], out_keys=["logits"]), action_spec)


class SoftQUpdate:
    """One step of soft Q-learning per call (:class:`~torchrl_irl.objectives.soft_q.SoftQLoss`), on a batch sampled
    from the replay (SQIL's, labelled 1/0; DAC's, priced by the discriminator): Adam over the Q-network, then the target network's soft update.

    Args:
        loss: ``SoftQLoss(reduction="mean")``.
        optimizer: over ``loss.parameters()``.
        target_update: the loss's ``SoftUpdate``.
        replay: the replay sampled (its transforms label the rows).

    Keyword Args:
        max_grad_norm: clip the gradient norm (``None`` or 0: no clipping).

    A non-finite loss skips the step, counts it and leaves the parameters unchanged
    (:class:`~torchrl_irl.trainers.updates.NonFiniteGuard`).
    """

    def __init__(
        self,
        loss: SoftQLoss,
        optimizer: torch.optim.Optimizer,
        target_update: SoftUpdate,
        replay: Any,
        *,
        max_grad_norm: float | None = None,
    ) -> None:
        if loss.reduction != "mean":
            raise ValueError(f"SoftQUpdate: expected SoftQLoss(reduction='mean'), got {loss.reduction!r}.")
        self.loss, self.optimizer, self.target_update, self.replay = loss, optimizer, target_update, replay
        self.max_grad_norm = max_grad_norm or None
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("soft-Q")
        self.steps = 0

    def __call__(self) -> dict[str, torch.Tensor]:
        """Sample, take one step; return detached diagnostics (tensors)."""
        return self.step(self.replay.sample())

    def step(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One step on an already labelled ``batch``."""
        out = self.loss(batch)
        total = out["loss_qvalue"]
        if self.guard.ok(total):
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
            self.optimizer.step()
            self.target_update.step()
            self.steps += 1
        metrics = {f"softq/{k}": v.detach() for k, v in out.items()}
        metrics["softq/reward_mean"] = batch.get(("next", "reward")).mean()
        return metrics

    def state_dict(self) -> dict[str, int]:
        return {"steps": self.steps, **self.guard.state_dict()}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.steps = int(state["steps"])
        self.guard.load_state_dict({k: state[k] for k in ("consecutive", "skipped")})


def make_sac_learner(
    action_spec: TensorSpec,
    obs_dim: int,
    replay: Any,
    *,
    hidden_sizes: Sequence[int],
    activation: str,
    gamma: float,
    tau: float,
    lr: float,
    alpha_init: float,
    fast_path: bool,
    device: torch.device | str | None = None,
) -> tuple[ProbabilisticTensorDictSequential, SACUpdate, dict[str, Any]]:
    """TorchRL's ``SACLoss`` (twin :class:`~torchrl_irl.trainers.dac_data.AbsorbingQNet` critics, learned
    temperature, per-row losses so absorbing rows leave the actor loss) + Adam + ``SoftUpdate``, as DAC builds it.

    Why 12 parameters: the SAC settings, each by keyword, as the recipe's config group names them.

    Returns ``(actor, SACUpdate, {"sac_loss", "sac_optim", "sac_update"})``.
    """
    if is_discrete(action_spec):
        raise ValueError(f"SAC needs continuous actions, got {type(action_spec).__name__} actions.")
    hidden = tuple(hidden_sizes)
    actor = make_actor(action_spec, obs_dim, hidden_sizes=hidden, activation=activation, in_key=NORM_KEY)
    actor = to_device(actor, device)
    qvalue = to_device(make_dac_qvalue(obs_dim, action_spec.shape[-1], hidden_sizes=hidden), device)
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=alpha_init,
        action_spec=action_spec,
        reduction="none",  # per-row losses: absorbing rows are masked out of the actor loss
        scalar_output_mode="exclude",
    )
    loss.make_value_estimator(gamma=gamma)
    to_device(loss, device)
    optim = torch.optim.Adam(loss.parameters(), lr=lr)
    update = SACUpdate(loss, optim, SoftUpdate(loss, tau=tau), replay, fast_path=fast_path)
    return actor, update, {"sac_loss": loss, "sac_optim": optim, "sac_update": update}


def make_soft_q_qvalue(
    action_spec: TensorSpec,
    obs_dim: int,
    *,
    hidden_sizes: Sequence[int],
    device: torch.device | str | None = None,
) -> TensorDictModule:
    """``Q(observation_dac, ·)``: one value per action on ``[observation_norm, absorbing indicator]``
    (:func:`~torchrl_irl.networks.make_discrete_qvalue`), the network of :func:`make_soft_q_learner`.

    Raises:
        ValueError: continuous actions.
    """
    if not is_discrete(action_spec):
        raise ValueError(f"soft Q-learning needs discrete actions, got {type(action_spec).__name__} actions.")
    n = int(action_spec.space.n)
    qvalue = make_discrete_qvalue(n, obs_dim + 1, hidden_sizes=tuple(hidden_sizes), in_key=DAC_OBS_KEY)
    return to_device(qvalue, device)


def make_soft_q_update(
    qvalue: TensorDictModule,
    replay: Any,
    *,
    gamma: float,
    tau: float,
    lr: float,
    alpha: float,
    device: torch.device | str | None = None,
) -> tuple[SoftQUpdate, dict[str, Any]]:
    """:class:`~torchrl_irl.objectives.soft_q.SoftQLoss` over ``qvalue`` with a soft-updated target, Adam, and the
    :class:`SoftQUpdate` sampling ``replay``; returns ``(update, {"softq_loss", "softq_optim", "softq_update"})``."""
    loss = to_device(SoftQLoss(qvalue, gamma=gamma, alpha=alpha), device)
    optim = torch.optim.Adam(loss.parameters(), lr=lr)
    update = SoftQUpdate(loss, optim, SoftUpdate(loss, tau=tau), replay)
    return update, {"softq_loss": loss, "softq_optim": optim, "softq_update": update}


def make_soft_q_learner(
    action_spec: TensorSpec,
    obs_dim: int,
    replay: Any,
    *,
    hidden_sizes: Sequence[int],
    gamma: float,
    tau: float,
    lr: float,
    alpha: float,
    device: torch.device | str | None = None,
) -> tuple[ProbabilisticTensorDictSequential, SoftQUpdate, dict[str, Any]]:
    """Soft Q-learning: ``Q(observation_dac, ·)`` (:func:`make_soft_q_qvalue`), its update
    (:func:`make_soft_q_update`); the actor is ``softmax(Q/α)`` over the same weights (:func:`soft_q_actor`).

    Returns ``(actor, SoftQUpdate, {"softq_loss", "softq_optim", "softq_update"})``.
    """
    qvalue = make_soft_q_qvalue(action_spec, obs_dim, hidden_sizes=hidden_sizes, device=device)
    update, parts = make_soft_q_update(qvalue, replay, gamma=gamma, tau=tau, lr=lr, alpha=alpha, device=device)
    return soft_q_actor(qvalue, action_spec, alpha=alpha), update, parts


class OffPolicyTrainer(Trainer):
    """Collect → replay → the updates the collected frames have bought; a step is one collected batch.

    The loop DAC and SQIL share (:meth:`train`), and how a batch is stored (:meth:`_store`); a subclass says what
    an update round is (:meth:`_updates`), how many updates it has taken (:meth:`_updates_taken`), the replay's
    size as logged (:meth:`_replay_metrics`), any counter logged every step (:meth:`_counters`), and sets
    :attr:`desc`, the progress bar's label.

    Args:
        collector: a :class:`~torchrl_irl.collectors.GymVectorCollector` or, on any env (dm-control included), a
            :class:`~torchrl_irl.distributed.SwitchingCollector` (its ``actor`` is switched between ``warmup_actor``
            and ``actor`` by the trainer); its ``total_frames`` is the budget.

    Keyword Args:
        replay: where the collected rows go (``extend``; on the CPU).
        actor, warmup_actor: the learned policy and the uniform one of the first ``init_random_frames`` frames.
        init_random_frames: frames collected with ``warmup_actor`` before the first update.
        utd_ratio: updates per collected frame after the warm-up.
        absorbing: complete terminations with the absorbing state (:mod:`~torchrl_irl.trainers.dac_data`).
        allow_variable_horizon: without ``absorbing``, accept terminations (else the first one raises).
        hooks: see :class:`~torchrl_irl.trainers.base.Trainer`; a callback's ``on_start(trainer)`` returning
            ``True`` ends the run before its first batch (:class:`~torchrl_irl.trainers.dac.StopAtScore` on a
            resumed run that had already reached its score).
        state: the subclass's counters: a :class:`~torchrl_irl.trainers.base.TrainerState` with ``batches``,
            ``absorbing_entries`` and ``saw_termination`` (``step`` counts env frames).
    """

    unit = "frames"
    desc = "off-policy"

    def __init__(
        self,
        collector: GymVectorCollector,
        *,
        replay: Any,
        actor: ProbabilisticTensorDictSequential,
        warmup_actor: ProbabilisticTensorDictSequential,
        init_random_frames: int,
        utd_ratio: float,
        absorbing: bool,
        allow_variable_horizon: bool = False,
        hooks: TrainerHooks | None = None,
        state: TrainerState,
    ) -> None:
        if utd_ratio <= 0 or init_random_frames < 0:
            raise ValueError(
                f"utd_ratio > 0 and init_random_frames >= 0 expected, got {utd_ratio} and {init_random_frames}."
            )
        super().__init__(hooks=hooks, state=state)
        self.collector, self.replay = collector, replay
        self._policy, self._warmup = TensorActor(actor), TensorActor(warmup_actor)
        self.init_random_frames, self.utd_ratio = int(init_random_frames), float(utd_ratio)
        self.absorbing, self.allow_variable_horizon = bool(absorbing), bool(allow_variable_horizon)

    def steps_due(self, frames: int) -> int:
        """Updates owed after ``frames`` collected frames: ``⌊(frames − init_random_frames) · utd_ratio⌋``."""
        return max(math.floor((frames - self.init_random_frames) * self.utd_ratio), 0)

    def train(self) -> TrainResult:
        """Run until the collector's budget is spent or a callback stops the run (the state is updated in place)."""
        st, collector = self.state, self.collector
        self._stop_reason = None
        for cb in self.hooks.callbacks:
            if hasattr(cb, "on_start") and cb.on_start(self):
                self._stop_reason = getattr(cb, "reason", type(cb).__name__)
        pbar = tqdm(total=collector.total_frames, initial=st.step, desc=self.desc, disable=not self.hooks.progress)
        while self._stop_reason is None and (collector.total_frames < 0 or collector.frames < collector.total_frames):
            t_iter, previous = time.perf_counter(), st.step
            collector.actor = self._warmup if st.step < self.init_random_frames else self._policy
            batch = collector.next_batch()
            n = batch.numel()
            st.step += n
            st.batches += 1
            metrics = self._store(batch)
            metrics.update(self._updates(self.steps_due(st.step) - self._updates_taken()))
            metrics["perf/env_steps_per_s"] = n / max(time.perf_counter() - t_iter, 1e-9)
            metrics.update(self._counters())
            pbar.update(n)
            if self.end_step(previous, metrics):
                break
            if "eval/normalized_score" in metrics:
                pbar.set_postfix(score=f"{metrics['eval/normalized_score']:.2f}")
        pbar.close()
        return self.finish()

    def _store(self, batch: TensorDictBase) -> dict[str, float]:
        """Add ``batch`` to the replay as :func:`~torchrl_irl.trainers.dac_data.dac_transitions` rows (absorbing
        entries after terminations); return the replay's size and absorbing count and the env's return of the
        episodes that ended (logged, never trained on)."""
        st = self.state
        batch = batch.cpu()  # the replay lives on the CPU
        terminated = batch.get(("next", "terminated"))
        if check_fixed_horizon(
            terminated,
            where=f"agent batch {st.batches}",
            allow_variable_horizon=self.absorbing or self.allow_variable_horizon,
        ):
            st.saw_termination = True
        rows = dac_transitions(batch, absorbing=self.absorbing)
        self.replay.extend(rows)
        st.absorbing_entries += int(rows.get(ABSORBING_KEY).sum())
        out = {**self._replay_metrics(), "replay/absorbing_entries": float(st.absorbing_entries)}
        done = batch.get(("next", "done")).squeeze(-1)
        if done.any():
            out["train/episode_return"] = float(batch.get(("next", "episode_reward")).squeeze(-1)[done].mean())
        return out

    # -- what each algorithm writes --------------------------------------------------------------------------------
    def _updates(self, todo: int) -> dict[str, float]:  # pragma: no cover - abstract
        """Take ``todo`` updates (counted in the state); return their metrics, averaged."""
        raise NotImplementedError

    def _updates_taken(self) -> int:  # pragma: no cover - abstract
        """Updates taken so far (the state's counter :meth:`steps_due` is compared with)."""
        raise NotImplementedError

    def _replay_metrics(self) -> dict[str, float]:  # pragma: no cover - abstract
        """The replay's size, as logged."""
        raise NotImplementedError

    def _counters(self) -> dict[str, float]:
        """Counters logged after every batch, beside the throughput (none by default)."""
        return {}
