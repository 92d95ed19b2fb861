"""A DAgger task: the interactive expert, the initial demos D_0, the returns that score a learner, the envs.

Two kinds: a gymnasium / dm_control id with a shipped (or user-trained) expert, whose demos are the shipped
ones or the user's own (``demo_path``); and the command-conditioned point-mass task
(:data:`~torchrl_irl.conditional.POINT_MASS_ENV_ID`) with its scripted expert, whose demos are collected here
and whose expert and random returns are measured on 100 seeded episodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torchrl.envs import EnvBase

from torchrl_irl.conditional import (
    COMMAND_KEY,
    POINT_MASS_ENV_ID,
    PointMassNavEnv,
    collect_command_demos,
    make_conditional_actor,
    make_scripted_expert,
    point_mass_env,
)
from torchrl_irl.dagger.relabel import ExpertRelabel
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.data import episode_returns, load_demo_source, load_expert, load_metadata, select_episodes
from torchrl_irl.data.validate import time_limit, validate_demos
from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.eval import normalized_score
from torchrl_irl.networks import is_discrete, make_actor
from torchrl_irl.trainers.dagger_parts import agreement_rate, validate_policy

__all__ = ["DAggerTask", "check_rollouts", "load_task", "with_obs_norm"]


@dataclass
class DAggerTask:
    """What a DAgger run learns from and is scored against (see the module docstring)."""

    env_id: str
    expert: Any
    probe_env: EnvBase
    demos: TensorDictBase  # validated against the env
    expert_return: float
    random_return: float
    max_steps: int  # rollouts stop here if the env has no time limit of its own

    @property
    def point_mass(self) -> bool:
        return self.env_id == POINT_MASS_ENV_ID

    def make_env(self, batch: int, seed: int, obs_norm: ObsNormStats | None = None) -> EnvBase:
        """The task's env, ``batch`` side by side for the point-mass task (gymnasium ids: one env), seeded."""
        if self.point_mass:
            return point_mass_env(batch, seed=seed, obs_norm=obs_norm)
        return make_env(self.env_id, seed=seed, obs_norm=obs_norm)

    def policy_kind(self, kind: str) -> str:
        """``auto``: ``branched`` when the observation has a command, else ``mlp``; ``branched`` needs one."""
        has_command = COMMAND_KEY in self.probe_env.observation_spec.keys()
        if kind == "auto":
            return "branched" if has_command else "mlp"
        if kind == "branched" and not has_command:
            raise ValueError(
                f"policy=branched needs a command in the observation; {self.env_id} has none. Use policy=mlp."
            )
        return kind

    def make_learner(
        self, kind: str, hidden_sizes: Sequence[int], head_sizes: Sequence[int], in_key: str = "observation"
    ) -> TensorDictModuleBase:
        """A fresh learner: an MLP actor, or the branched one (one head per command) for ``kind="branched"``."""
        spec, obs_dim = self.probe_env.action_spec, self.probe_env.observation_spec["observation"].shape[-1]
        if kind == "branched":
            n = self.probe_env.num_commands
            hidden, heads = tuple(hidden_sizes), tuple(head_sizes)
            return make_conditional_actor(kind, spec, obs_dim, n, hidden_sizes=hidden, head_sizes=heads, in_key=in_key)
        return make_actor(spec, obs_dim, hidden_sizes=tuple(hidden_sizes), in_key=in_key)

    def agreement(self, tol: float) -> partial:
        """``(learner_action, expert_action) -> rate`` for this action space (:func:`agreement_rate`)."""
        spec = self.probe_env.action_spec
        if is_discrete(spec):
            return partial(agreement_rate, discrete=True, tol=tol)
        return partial(agreement_rate, discrete=False, low=spec.space.low, high=spec.space.high, tol=tol)

    def validator(self, env: EnvBase, *, num_episodes: int, seed: int, agreement_tol: float) -> partial:
        """``validate(actor) -> metrics`` on ``env`` (:func:`validate_policy`), with its own expert counters."""
        spec = self.probe_env.action_spec
        discrete = is_discrete(spec)
        return partial(
            validate_policy,
            env=env,
            relabel=ExpertRelabel(self.expert),  # its own counters: validation labels are not training labels
            num_episodes=num_episodes,
            max_steps=self.max_steps,
            seed=seed,
            discrete=discrete,
            action_low=None if discrete else spec.space.low,
            action_high=None if discrete else spec.space.high,
            agreement_tol=agreement_tol,
            expert_return=self.expert_return,
            random_return=self.random_return,
        )

    def returns(self, policy: TensorDictModuleBase, env: EnvBase, num_episodes: int, seed: int) -> tuple[float, float]:
        """Mean and std of ``policy``'s episode returns on ``env`` (deterministic actions, seeded)."""
        rets = episode_returns(rollout_episodes(policy, env, num_episodes, max_steps=self.max_steps, seed=seed))
        return float(rets.mean()), float(rets.std(unbiased=False)) if rets.numel() > 1 else 0.0

    def score(self, ret: float) -> float:
        """``ret`` normalised: 0 the random policy, 1 the expert."""
        return normalized_score(ret, self.expert_return, self.random_return)

    def worker_env_fn(self, envs_per_worker: int, obs_norm: ObsNormStats | None = None) -> partial:
        """``fn(seed=...)`` building one collector worker's envs (picklable)."""
        if self.point_mass:
            return partial(point_mass_env, envs_per_worker, obs_norm=obs_norm)
        return partial(make_env, self.env_id, obs_norm=obs_norm)


def load_task(
    env_id: str,
    *,
    num_demos: int,
    seed: int,
    demo_root: str | None = None,
    demo_path: str | None = None,
    max_episode_steps: int = 1000,
) -> DAggerTask:
    """The expert, the first ``num_demos`` demo episodes (validated) and the scoring returns of ``env_id``.

    The labelling expert's returns score the learner unless the user's demo directory has its own metadata.json.
    """
    if num_demos < 1:
        raise ValueError(f"num_demos: DAgger starts from BC on >= 1 expert episode, got {num_demos}.")
    if env_id == POINT_MASS_ENV_ID:
        expert, probe_env = make_scripted_expert(), PointMassNavEnv()
        demos = collect_command_demos(expert, num_demos, seed=seed + 10_000)
        returns_env, horizon = PointMassNavEnv((100,)), probe_env.horizon
        expert_r, random_r = (
            float(episode_returns(rollout_episodes(p, returns_env, 100, max_steps=horizon, seed=0)).mean())
            for p in (expert, None)
        )
        max_steps = horizon
    else:
        meta = load_metadata(env_id, demo_root, scoring=True)
        probe_env = make_env(env_id)
        expert = load_expert(env_id, root=demo_root, env=probe_env)
        all_demos, demo_meta = load_demo_source(env_id, demo_path=demo_path, root=demo_root)
        meta = demo_meta or meta
        demos = select_episodes(all_demos, num_demos)
        expert_r, random_r = meta["expert_return_mean"], meta["random_return_mean"]
        max_steps = max_episode_steps
    demos = validate_demos(demos, env=probe_env, source=f"{env_id} demos", max_episode_steps=time_limit(env_id))
    return DAggerTask(env_id, expert, probe_env, demos, expert_r, random_r, max_steps)


def with_obs_norm(actor: TensorDictModuleBase, obs_norm: ObsNormStats) -> TensorDictSequential:
    """``actor`` preceded by the frozen normaliser (for evaluation helpers that build their own raw env)."""
    norm = TensorDictModule(lambda x: (x - obs_norm.loc) / obs_norm.scale, in_keys=["observation"], out_keys=[NORM_KEY])
    return TensorDictSequential(norm, actor)


def check_rollouts(
    env_id: str,
    collector: str,
    num_envs: int,
    num_workers: int | None,
    frames_per_round: int,
    total_frames: int | None,
    num_rounds: int,
) -> int:
    """Check DAgger's collection settings against the task before any work; return the number of rounds.

    ``total_frames``, when set, is the budget instead of ``num_rounds`` (a multiple of ``frames_per_round``).
    """
    workers = num_workers or 1
    if num_workers is not None and collector != "multisync":
        raise ValueError(f"num_workers: set with collector=multisync only, got collector={collector!r}.")
    if env_id == POINT_MASS_ENV_ID and num_envs % workers:  # gymnasium ids: one env per worker
        raise ValueError(f"num_workers: expected a divisor of num_envs={num_envs}, got {workers}.")
    if total_frames is not None:
        if total_frames % frames_per_round:
            raise ValueError(
                f"total_frames={total_frames} is not a multiple of frames_per_round={frames_per_round}; "
                "DAgger collects whole rounds."
            )
        num_rounds = total_frames // frames_per_round
    if frames_per_round % num_envs:
        raise ValueError(f"num_envs: expected >= 1 dividing frames_per_round={frames_per_round}, got {num_envs}.")
    if num_envs > 1 and env_id != POINT_MASS_ENV_ID:
        raise ValueError(
            f"num_envs: vectorised collection is for {POINT_MASS_ENV_ID} only; use num_envs=1 for {env_id}."
        )
    return num_rounds
