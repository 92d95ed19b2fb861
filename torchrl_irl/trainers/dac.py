"""Off-policy adversarial imitation (DAC, Kostrikov et al. 2019, arXiv:1809.02925): the loop and the run around it.

One iteration, data flowing one way::

    lean collector ──frames_per_batch──▶ dac_transitions (absorbing entries) ──▶ agent replay (no reward stored)
                                                                                     │ uniform samples
         expert rows (same transform) ──▶ discriminator step  ◀── agent side ────────┤
                                                                                     ▼ priced by the live D
                                                        SACLoss step (+ SoftUpdate) ◀── ("next","reward")

The first ``init_random_frames`` frames are collected with uniform random actions, then with the SAC policy;
after the warm-up each batch of ``n`` frames buys ``n · utd_ratio`` SAC steps (counted from the warm-up's end,
so a resumed run takes exactly the same steps), with one discriminator step every ``discriminator_every`` SAC
steps, before it. The discriminator never sees the env reward (the demos' is removed when they are prepared);
the SAC step never sees a stored reward.

A finished run (and every checkpoint) exports its learned reward to ``<run dir>/reward``
(:mod:`torchrl_irl.rewards.artefact`, :class:`DACRewardExport`), the artefact the GAIL / AIRL recipes write:
:meth:`~torchrl_irl.rewards.transform.LearnedReward.from_run` and ``recipes/reward_transfer`` load it, reading raw
observations (the normaliser and the absorbing indicator are rebuilt inside).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from torchrl.data import ReplayBuffer
from tqdm import tqdm

from torchrl_irl.collectors import GymVectorCollector
from torchrl_irl.devices import check_on_device, module_device
from torchrl_irl.envs import ObsNormStats, parse_env_id
from torchrl_irl.eval import BatchedEvaluator, score_from_metadata
from torchrl_irl.modules import TensorActor
from torchrl_irl.rewards.artefact import REWARD_DIR, export_reward
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.adversarial import check_fixed_horizon
from torchrl_irl.trainers.common import RunContext, write_summary
from torchrl_irl.trainers.dac_data import ABSORBING_KEY, DAC_OBS_KEY, dac_transitions
from torchrl_irl.trainers.updates import DiscriminatorUpdate
from torchrl_irl.trainers.updates_sac import SACUpdate

logger = logging.getLogger(__name__)

__all__ = ["DACRewardExport", "DACState", "DACTrainer", "dac_reward_probe", "run_dac"]


@dataclass
class DACRewardExport:
    """What :func:`run_dac` needs to export the learned reward (``<run dir>/reward``).

    Attributes:
        reward: the replay's pricing transform (the live discriminator, the form SAC is trained on).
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


def dac_reward_probe(demos: TensorDictBase, num: int = 64) -> TensorDict:
    """``num`` demo transitions spread over the set, with the raw keys an exported DAC reward reads (observation,
    action, ``next`` observation and flags), on the CPU."""
    idx = torch.linspace(0, demos.shape[0] - 1, min(num, demos.shape[0])).long()
    keys = ["observation", "action", *(("next", k) for k in ("observation", "terminated", "truncated", "done"))]
    return demos[idx].select(*keys, strict=False).clone().cpu()


@dataclass
class DACState:
    """Counters of a DAC run (checkpointed)."""

    frames: int = 0
    batches: int = 0
    sac_steps: int = 0
    discriminator_steps: int = 0
    absorbing_entries: int = 0
    wall_time_s: float = 0.0
    saw_termination: bool = False
    eval_curve: list = field(default_factory=list)

    def state_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "batches": self.batches,
            "sac_steps": self.sac_steps,
            "discriminator_steps": self.discriminator_steps,
            "absorbing_entries": self.absorbing_entries,
            "wall_time_s": self.wall_time_s,
            "saw_termination": self.saw_termination,
            "eval_curve": [list(map(float, row)) for row in self.eval_curve],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in ("frames", "batches", "sac_steps", "discriminator_steps", "absorbing_entries"):
            setattr(self, name, int(state[name]))
        self.wall_time_s = float(state["wall_time_s"])
        self.saw_termination = bool(state["saw_termination"])
        self.eval_curve = [list(row) for row in state["eval_curve"]]


class DACTrainer:
    """Collect → replay → (discriminator step on replay vs demos → SAC step on a freshly priced replay batch)×k.

    Args:
        collector: a :class:`~torchrl_irl.collectors.GymVectorCollector` running ``actor`` (its ``actor`` is
            switched between the warm-up policy and ``actor`` by the trainer).

    Keyword Args:
        replay: the agent replay (:func:`~torchrl_irl.trainers.dac_data.make_agent_replay`).
        discriminator_update: a :class:`~torchrl_irl.trainers.updates.DiscriminatorUpdate` holding the expert rows
            (``num_updates=1``), called with one replay sample of ``discriminator_batch_size`` rows per step.
        sac_update: the :class:`~torchrl_irl.trainers.updates_sac.SACUpdate` over the same replay.
        actor: the SAC policy; ``warmup_actor`` collects the first ``init_random_frames`` frames.
        absorbing: complete terminations with the absorbing state (:mod:`~torchrl_irl.trainers.dac_data`).
        allow_variable_horizon: without ``absorbing``, accept terminations (else the first one raises).
        utd_ratio: SAC steps per collected frame after the warm-up.
        discriminator_every: one discriminator step every this many SAC steps.
        discriminator_batch_size: agent rows per discriminator step.
        stop_at_score: end the run before ``total_frames`` once the last ``stop_patience`` evaluations all reached
            this expert-normalised score (``None``: run the whole budget). Read from the evaluation curve, so a
            resumed run that had already reached it stops at once.
        stop_patience: consecutive evaluations at or above ``stop_at_score`` that end the run.
        state, eval_fn, eval_interval, log_fn, checkpoint_fn, progress, total_frames: as for
            :class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer`.
        device: the learner's device (``None`` or the CPU: nothing moves). The collector's batches come back to the
            CPU, where the replay lives; each sampled batch goes to the device as the replay's transform (a
            :class:`~torchrl_irl.rewards.transform.LearnedReward` on the device) prices it; the first one is checked
            to find every part there (:func:`~torchrl_irl.devices.check_on_device`).
    """

    def __init__(
        self,
        collector: GymVectorCollector,
        *,
        replay: ReplayBuffer,
        discriminator_update: DiscriminatorUpdate,
        sac_update: SACUpdate,
        actor: ProbabilisticTensorDictSequential,
        warmup_actor: ProbabilisticTensorDictSequential,
        init_random_frames: int,
        utd_ratio: float,
        discriminator_every: int,
        discriminator_batch_size: int,
        absorbing: bool,
        allow_variable_horizon: bool = False,
        state: DACState | None = None,
        eval_fn: Callable[[], dict[str, float]] | None = None,
        eval_interval: int | None = None,
        log_fn: Callable[[dict[str, float], int], None] | None = None,
        checkpoint_fn: Callable[[int], None] | None = None,
        progress: bool = True,
        total_frames: int | None = None,
        device: torch.device | str | None = None,
        stop_at_score: float | None = None,
        stop_patience: int = 2,
    ) -> None:
        if stop_at_score is not None and (eval_fn is None or not eval_interval or stop_patience < 1):
            raise ValueError(
                f"stop_at_score={stop_at_score} needs an evaluation (eval_fn and eval_interval) and stop_patience >= "
                f"1, got eval_interval={eval_interval}, stop_patience={stop_patience}."
            )
        if utd_ratio <= 0 or discriminator_every < 1 or init_random_frames < 0:
            raise ValueError(
                f"utd_ratio > 0, discriminator_every >= 1 and init_random_frames >= 0 expected, got {utd_ratio}, "
                f"{discriminator_every}, {init_random_frames}."
            )
        self.collector = collector
        self.replay = replay
        self.discriminator_update = discriminator_update
        self.sac_update = sac_update
        self._policy, self._warmup = TensorActor(actor), TensorActor(warmup_actor)
        self.init_random_frames = int(init_random_frames)
        self.utd_ratio = float(utd_ratio)
        self.discriminator_every = int(discriminator_every)
        self.discriminator_batch_size = int(discriminator_batch_size)
        self.absorbing = bool(absorbing)
        self.allow_variable_horizon = bool(allow_variable_horizon)
        self.state = state if state is not None else DACState()
        self.eval_fn = eval_fn
        self.eval_interval = eval_interval
        self.log_fn = log_fn
        self.checkpoint_fn = checkpoint_fn
        self.progress = progress
        self.total_frames = total_frames
        self.device = None if device is None or torch.device(device).type == "cpu" else torch.device(device)
        self._device_checked = False
        self.stop_at_score = None if stop_at_score is None else float(stop_at_score)
        self.stop_patience = int(stop_patience)

    def reached_target(self) -> bool:
        """Whether the last ``stop_patience`` evaluations all scored at least ``stop_at_score``."""
        if self.stop_at_score is None:
            return False
        last = self.state.eval_curve[-self.stop_patience :]
        return len(last) == self.stop_patience and all(row[2] >= self.stop_at_score for row in last)

    def steps_due(self, frames: int) -> int:
        """SAC steps owed after ``frames`` collected frames: ``⌊(frames − init_random_frames) · utd_ratio⌋``."""
        return max(math.floor((frames - self.init_random_frames) * self.utd_ratio), 0)

    def _evaluate(self, metrics: dict[str, float]) -> None:
        if self.eval_fn is None:
            return
        with torch.random.fork_rng(devices=[]):  # evaluating never moves the training randomness
            res = self.eval_fn()
        metrics.update(res)
        self.state.eval_curve.append(
            [self.state.frames, res.get("eval/return", math.nan), res.get("eval/normalized_score", math.nan)]
        )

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

    def train(self) -> DACState:
        """Run until the collector is exhausted; return the state (also updated in place)."""
        st, collector = self.state, self.collector
        pbar = tqdm(total=self.total_frames, initial=st.frames, desc="dac", disable=not self.progress)
        next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval if self.eval_interval else None
        evaluated_at = None
        t_start = time.perf_counter() - st.wall_time_s
        while (collector.total_frames < 0 or collector.frames < collector.total_frames) and not self.reached_target():
            t_iter = time.perf_counter()
            collector.actor = self._warmup if st.frames < self.init_random_frames else self._policy
            batch = collector.next_batch()
            n = batch.numel()
            st.frames += n
            st.batches += 1
            metrics = self._store(batch)
            todo = self.steps_due(st.frames) - st.sac_steps
            metrics.update(self._updates(todo))
            metrics["perf/env_steps_per_s"] = n / max(time.perf_counter() - t_iter, 1e-9)
            metrics["perf/sac_steps"] = float(st.sac_steps)
            if next_eval is not None and st.frames >= next_eval:
                next_eval = (st.frames // self.eval_interval + 1) * self.eval_interval
                self._evaluate(metrics)
                evaluated_at = st.frames
            if self.log_fn is not None:
                self.log_fn(metrics, st.frames)
            st.wall_time_s = time.perf_counter() - t_start
            if self.checkpoint_fn is not None:
                self.checkpoint_fn(st.frames)
            pbar.update(n)
            if "eval/normalized_score" in metrics:
                pbar.set_postfix(score=f"{metrics['eval/normalized_score']:.2f}")
        if self.reached_target():
            logger.info(
                "dac: the last %d evaluations reached %.2f: stopping at %d env steps (budget %s)",
                self.stop_patience,
                self.stop_at_score,
                st.frames,
                self.total_frames,
            )
        elif self.eval_fn is not None and evaluated_at != st.frames and st.frames > 0:
            metrics = {}
            self._evaluate(metrics)
            if self.log_fn is not None:
                self.log_fn(metrics, st.frames)
        st.wall_time_s = time.perf_counter() - t_start
        pbar.close()
        return st

    def _store(self, batch: TensorDictBase) -> dict[str, float]:
        st = self.state
        if self.device is not None:
            batch = batch.cpu()  # the replay lives on the CPU (make_agent_replay)
        terminated = batch.get(("next", "terminated"))
        if check_fixed_horizon(
            terminated,
            where=f"agent batch {st.batches}",
            allow_variable_horizon=self.absorbing or self.allow_variable_horizon,
        ):
            st.saw_termination = True
        rows = dac_transitions(batch, absorbing=self.absorbing)
        self.replay.extend(rows)
        added = int(rows.get(ABSORBING_KEY).sum())
        st.absorbing_entries += added
        out = {"replay/size": float(len(self.replay)), "replay/absorbing_entries": float(st.absorbing_entries)}
        done = batch.get(("next", "done")).squeeze(-1)
        if done.any():
            out["train/episode_return"] = float(batch.get(("next", "episode_reward")).squeeze(-1)[done].mean())
        return out


def run_dac(
    cfg: Any,
    run: RunContext,
    argv: list[str],
    *,
    actor: ProbabilisticTensorDictSequential,
    warmup_actor: ProbabilisticTensorDictSequential,
    obs_norm: ObsNormStats,
    meta: dict | None,
    replay: ReplayBuffer,
    discriminator_update: DiscriminatorUpdate,
    sac_update: SACUpdate,
    demo_transitions: int,
    components: dict[str, Any],
    reward_export: DACRewardExport | None = None,
) -> dict[str, Any]:
    """The collector, checkpointer (replay included: a bitwise resume), loop, final evaluation and summary.json.

    ``cfg`` provides ``env``, ``seed``, ``num_envs``, ``frames_per_batch``, ``total_frames``, ``init_random_frames``,
    ``utd_ratio``, ``discriminator_every``, ``discriminator_batch_size``, ``absorbing_state``,
    ``allow_variable_horizon``, ``eval_interval``, ``eval_episodes``, ``final_eval_episodes``,
    ``checkpoint_interval``, ``num_demos``, ``progress``. ``components`` are the algorithm's checkpointed parts
    (networks, losses, optimisers, generators). ``reward_export``: the learned reward is exported to
    ``<run dir>/reward`` at every checkpoint and at the end.

    Raises:
        ValueError: a non-gymnasium env id (the lean collector steps gymnasium envs only), or a resume whose
            observation statistics differ from the demos selected now.
    """
    if cfg.stop_at_score is not None and meta is None:
        raise ValueError(
            f"stop_at_score={cfg.stop_at_score}: the score is expert-normalised, and these demos carry no expert and "
            "random returns (metadata.json); set stop_at_score=null or use demos with metadata."
        )
    if parse_env_id(cfg.env)[0] != "gym":
        raise ValueError(f"dac: env={cfg.env!r} is not a gymnasium id; this recipe collects with the lean collector.")
    collector = GymVectorCollector(
        cfg.env,
        actor,
        num_envs=cfg.num_envs,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=cfg.total_frames,
        obs_norm=obs_norm,
        seed=cfg.seed,
        device=module_device(actor),
    )
    state = DACState()
    saved_norm = ObsNormStats.from_state_dict(obs_norm.state_dict())
    ckpt = run.checkpointer(
        cfg.checkpoint_interval,
        **components,
        replay_buffer=replay,
        discriminator_update=discriminator_update,
        sac_update=sac_update,
        collector=collector,
        obs_norm=saved_norm,
        state=state,
    )
    if not (torch.equal(saved_norm.loc, obs_norm.loc) and torch.equal(saved_norm.scale, obs_norm.scale)):
        raise ValueError(
            "resume: the checkpoint's observation statistics differ from those of the demos selected now "
            "(env, num_demos, subsample_every or demo_root changed?); resume with the same settings."
        )
    frames_at_start = state.frames
    evaluator = BatchedEvaluator(cfg.env, obs_norm=obs_norm)

    def eval_fn() -> dict[str, float]:
        res = evaluator(actor, num_episodes=cfg.eval_episodes, seed=cfg.seed + 10_000)
        out = {"eval/return": res.mean_return}
        if meta is not None:
            out["eval/normalized_score"] = score_from_metadata(res.mean_return, meta)
        return out

    def export(frames: int) -> None:
        if reward_export is None:
            return
        export_reward(
            run.run_dir / REWARD_DIR,
            reward_export.reward,
            network_spec=reward_export.network_spec,
            description=f"{reward_export.description}; {frames} env steps",
            obs_norm=obs_norm,
            probe=reward_export.probe,
            env_id=cfg.env,
            frames=frames,
            absorbing_key=DAC_OBS_KEY,
            absorbing_on_termination=bool(cfg.absorbing_state),
            refused_forms=reward_export.refused_forms,
        )

    def checkpoint(frames: int) -> None:
        if ckpt.save(frames) is not None:
            export(frames)

    trainer = DACTrainer(
        collector,
        replay=replay,
        discriminator_update=discriminator_update,
        sac_update=sac_update,
        actor=actor,
        warmup_actor=warmup_actor,
        init_random_frames=cfg.init_random_frames,
        utd_ratio=cfg.utd_ratio,
        discriminator_every=cfg.discriminator_every,
        discriminator_batch_size=cfg.discriminator_batch_size,
        absorbing=cfg.absorbing_state,
        allow_variable_horizon=cfg.allow_variable_horizon,
        state=state,
        eval_fn=eval_fn,
        eval_interval=cfg.eval_interval,
        log_fn=run.log,
        checkpoint_fn=checkpoint,
        progress=cfg.progress,
        total_frames=cfg.total_frames,
        device=module_device(actor),
        stop_at_score=cfg.stop_at_score,
        stop_patience=cfg.stop_patience,
    )
    trainer.train()
    collector.shutdown()
    ckpt.save(state.frames, force=True)
    export(state.frames)
    final = evaluator(actor, num_episodes=cfg.final_eval_episodes, seed=cfg.seed + 20_000)
    evaluator.close()
    score = score_from_metadata(final.mean_return, meta)
    run.log({"final/return": final.mean_return, "final/normalized_score": score}, state.frames)
    summary = {
        "algo": "dac",
        "env": cfg.env,
        "seed": cfg.seed,
        "num_demos": cfg.num_demos,
        "demo_transitions": demo_transitions,
        "env_steps": state.frames,
        "env_steps_this_session": state.frames - frames_at_start,
        "sac_steps": state.sac_steps,
        "discriminator_steps": state.discriminator_steps,
        "absorbing_entries": state.absorbing_entries,
        "final_eval_return": final.mean_return,
        "final_eval_return_std": final.std_return,
        "final_eval_episodes": cfg.final_eval_episodes,
        "normalized_score": score,
        "expert_return_mean": meta["expert_return_mean"] if meta is not None else None,
        "random_return_mean": meta["random_return_mean"] if meta is not None else None,
        "eval_curve": state.eval_curve,
        "stop_at_score": cfg.stop_at_score,
        "stopped_at_target": trainer.reached_target(),
        "wall_time_s": state.wall_time_s,
        "env_steps_per_s": state.frames / max(state.wall_time_s, 1e-9),
        "saw_termination": state.saw_termination,
        "absorbing_state": bool(cfg.absorbing_state),
        "discriminator": cfg.get("discriminator", "gail"),
        "state_only": bool(cfg.get("state_only", False)),
        "command": "python recipes/dac/train.py " + " ".join(argv),
    }
    write_summary(run.run_dir, summary)
    run.close()
    logger.info(
        "DAC %s: return %.1f ± %.1f, normalised score %s, %d env steps, %d SAC steps in %.0f s",
        cfg.env,
        final.mean_return,
        final.std_return,
        "n/a" if score is None else f"{score:.3f}",
        state.frames,
        state.sac_steps,
        state.wall_time_s,
    )
    return summary
