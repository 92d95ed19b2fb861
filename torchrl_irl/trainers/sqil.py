"""SQIL (Reddy, Dragan & Levine 2019, arXiv:1905.11108): soft RL on demonstrations rewarded 1 and agent rows 0.

One iteration, data flowing one way::

    lean collector ──frames_per_batch──▶ dac_transitions (absorbing entries) ──▶ agent replay  (ConstantReward 0)
                                                                                     │ half of each batch
          demonstrations (same rows, fixed) ───────────────────────▶ demo replay   (ConstantReward 1)
                                                                                     ▼ the other half
                                   SACUpdate (continuous) | SoftQUpdate (discrete) ◀── one balanced batch

The two replays are TorchRL's :class:`~torchrl.data.OfflineToOnlineReplayBuffer` (:func:`make_sqil_replay`): its
offline side the demonstrations, its online side the agent's transitions, every sample exactly ``demo_fraction``
demonstrations (SQIL: half) and the rest agent rows, each side labelled by its own
:class:`~torchrl_irl.rewards.sqil.ConstantReward`. Continuous actions train the project's SAC
(:class:`~torchrl_irl.trainers.updates_sac.SACUpdate`, the step DAC takes, its written-out fast path included);
discrete ones soft Q-learning (:class:`SoftQUpdate` over :class:`~torchrl_irl.objectives.soft_q.SoftQLoss`),
acting with ``softmax(Q/α)`` (:func:`soft_q_actor`; both live in :mod:`~torchrl_irl.trainers.offpolicy`, beside
the loop :class:`SQILTrainer` shares with DAC, and are importable from here). Terminations become absorbing
transitions as in DAC (:mod:`~torchrl_irl.trainers.dac_data`), on both sides.

The first ``init_random_frames`` frames are collected with uniform random actions; after them each batch of ``n``
frames buys ``n · utd_ratio`` updates (counted from the warm-up's end, so a resumed run takes exactly the same
steps). Nothing here reads an env reward: the demos' is dropped when they are prepared and the agent's rows are
stored without one.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, OfflineToOnlineReplayBuffer, ReplayBuffer, TensorSpec

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.envs import NORM_KEY
from torchrl_irl.networks import probabilistic_actor
from torchrl_irl.rewards.sqil import AGENT_REWARD, DEMO_REWARD, ConstantReward
from torchrl_irl.trainers.base import TrainerHooks, TrainerState
from torchrl_irl.trainers.offpolicy import OffPolicyTrainer, SoftQLogits, SoftQUpdate, soft_q_actor
from torchrl_irl.trainers.updates_sac import SACUpdate

logger = logging.getLogger(__name__)

__all__ = [
    "SQILState",
    "SQILTrainer",
    "SoftQLogits",
    "SoftQUpdate",
    "make_sqil_replay",
    "soft_q_actor",
    "uniform_discrete_actor",
]


def make_sqil_replay(
    demo_rows: TensorDictBase,
    capacity: int,
    batch_size: int,
    *,
    demo_fraction: float = 0.5,
    device: torch.device | str | None = None,
) -> OfflineToOnlineReplayBuffer:
    """The demonstrations and the agent's replay, sampled together: every batch exactly ``demo_fraction`` demos.

    Args:
        demo_rows: the demonstrations as replay rows (:func:`~torchrl_irl.trainers.dac_data.dac_transitions`),
            without a reward; stored once, on the CPU, labelled :data:`~torchrl_irl.rewards.sqil.DEMO_REWARD`.
        capacity: the agent replay's capacity; its rows are labelled :data:`~torchrl_irl.rewards.sqil.AGENT_REWARD`.
        batch_size: rows per sample, both sides together.

    Keyword Args:
        demo_fraction: the demonstrations' share of each batch (SQIL: 0.5), in ``(0, 1)``.
        device: where each sample goes (``None`` or the CPU: nothing moves).

    Raises:
        ValueError: a non-positive capacity or batch size, a fraction outside ``(0, 1)``, or fewer demo rows than
            the demos' part of a batch.
    """
    if capacity < 1 or batch_size < 2:
        raise ValueError(f"buffer_size >= 1 and batch_size >= 2 expected, got {capacity} and {batch_size}.")
    if not 0.0 < demo_fraction < 1.0:
        raise ValueError(f"demo_fraction: expected 0 < fraction < 1 (SQIL: 0.5), got {demo_fraction}.")
    n_demo = round(demo_fraction * batch_size)
    if demo_rows.shape[0] < n_demo:
        raise ValueError(
            f"make_sqil_replay: {demo_rows.shape[0]} demonstration rows, fewer than the {n_demo} of each batch "
            f"(batch_size={batch_size} x demo_fraction={demo_fraction}); use more demos or a smaller batch_size."
        )
    if ("next", "reward") in demo_rows.keys(True):
        raise ValueError(
            "make_sqil_replay: the demonstration rows carry ('next', 'reward') (the env's); drop it first "
            "(prepare_demos does): SQIL's learner reads its own labels only."
        )
    rows = demo_rows.cpu()
    demos = ReplayBuffer(storage=LazyTensorStorage(rows.shape[0]), transform=ConstantReward(DEMO_REWARD))
    demos.extend(rows)
    move = None if device is None or torch.device(device).type == "cpu" else _ToDevice(torch.device(device))
    replay = OfflineToOnlineReplayBuffer(
        demos, online_capacity=capacity, offline_fraction=demo_fraction, batch_size=batch_size, transform=move
    )
    replay.online_buffer.append_transform(ConstantReward(AGENT_REWARD))
    return replay


class _ToDevice:
    def __init__(self, device: torch.device) -> None:
        self.device = device

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        return batch.to(self.device)


class _ZeroLogits(nn.Module):
    def __init__(self, num_actions: int) -> None:
        super().__init__()
        self.num_actions = int(num_actions)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation.new_zeros(*observation.shape[:-1], self.num_actions)


def uniform_discrete_actor(action_spec: TensorSpec, *, in_key: str = NORM_KEY) -> ProbabilisticTensorDictSequential:
    """Uniformly random discrete actions (the warm-up frames), built like the trained actor so the lean collector
    runs both the same way."""
    n = int(action_spec.space.n)
    return probabilistic_actor(TensorDictModule(_ZeroLogits(n), in_keys=[in_key], out_keys=["logits"]), action_spec)


@dataclass
class SQILState(TrainerState):
    """Counters of a SQIL run (checkpointed); ``step`` counts env frames."""

    batches: int = 0
    updates: int = 0
    absorbing_entries: int = 0
    saw_termination: bool = False

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for name in ("batches", "updates", "absorbing_entries"):
            setattr(self, name, int(getattr(self, name)))
        self.wall_time_s, self.saw_termination = float(self.wall_time_s), bool(self.saw_termination)


class SQILTrainer(OffPolicyTrainer):
    """Collect → agent replay → (one balanced, labelled batch → SAC or soft-Q step) × k.

    The loop is :class:`~torchrl_irl.trainers.offpolicy.OffPolicyTrainer`'s; an update round here is one step of
    ``update``.

    Args:
        collector: a :class:`~torchrl_irl.collectors.GymVectorCollector` or, on any env (dm-control included), a
            :class:`~torchrl_irl.distributed.SwitchingCollector` (its ``actor`` is switched between ``warmup_actor``
            and ``actor`` by the trainer); its ``total_frames`` is the budget.

    Keyword Args:
        replay: :func:`make_sqil_replay` (the collected rows go to its online side).
        update: :class:`~torchrl_irl.trainers.updates_sac.SACUpdate` or :class:`SoftQUpdate` over ``replay``.
        actor, warmup_actor: the learned policy and the uniform one of the first ``init_random_frames`` frames.
        init_random_frames: frames collected with ``warmup_actor`` before the first update.
        utd_ratio: updates per collected frame after the warm-up.
        absorbing: complete terminations with the absorbing state (:mod:`~torchrl_irl.trainers.dac_data`).
        allow_variable_horizon: without ``absorbing``, accept terminations (else the first one raises).
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer` (a step is one collected batch; the counter is
            env frames).

    Why 11 constructor parameters: the trainer takes its parts and settings by keyword, so the recipe shows what
    the loop uses.
    """

    desc = "sqil"

    def __init__(
        self,
        collector: GymVectorCollector,
        *,
        replay: OfflineToOnlineReplayBuffer,
        update: SACUpdate | SoftQUpdate,
        actor: ProbabilisticTensorDictSequential,
        warmup_actor: ProbabilisticTensorDictSequential,
        init_random_frames: int,
        utd_ratio: float,
        absorbing: bool,
        allow_variable_horizon: bool = False,
        hooks: TrainerHooks | None = None,
        state: SQILState | None = None,
    ) -> None:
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
            state=state if state is not None else SQILState(),
        )
        self.update = update

    def _updates(self, todo: int) -> dict[str, float]:
        out: list[dict[str, torch.Tensor]] = []
        for _ in range(todo):
            out.append(self.update())
            self.state.updates += 1
        if not out:
            return {}
        return {k: float(torch.stack([m[k] for m in out]).float().mean()) for k in out[0]}

    def _updates_taken(self) -> int:
        return self.state.updates

    def _replay_metrics(self) -> dict[str, float]:
        return {"replay/agent_size": float(len(self.replay.online_buffer))}
