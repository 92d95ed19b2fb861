"""IQ-Learn's training loop: offline (demonstrations only) or online (demonstrations + an agent replay)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import ReplayBuffer, TensorSpec
from torchrl.objectives import SoftUpdate
from tqdm import tqdm

from torchrl_irl.data.validate import check_batch_size
from torchrl_irl.networks import is_discrete, soft_q_policy
from torchrl_irl.objectives.iq_learn import IQLearnLoss
from torchrl_irl.rewards.artefact import REWARD_DIR, build_reward_network, export_reward, reward_network_spec
from torchrl_irl.rewards.soft_q import IQ_REWARD_KEY
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.backprop_iq import WrittenOutIQLearn
from torchrl_irl.trainers.base import Trainer, TrainerHooks, TrainerState, TrainResult
from torchrl_irl.trainers.updates import NonFiniteGuard

logger = logging.getLogger(__name__)

__all__ = [
    "IQLearnNetworks",
    "IQLearnTrainer",
    "IQLearnUpdate",
    "export_iq_reward",
    "iq_learn_networks",
    "iq_optimizer",
]

CRITIC_TERMS = ("loss_softq", "loss_value", "loss_chi2")
ACTOR_TERMS = ("loss_actor", "loss_bc")  # continuous only; loss_bc only with bc_coef > 0


@dataclass
class IQLearnNetworks:
    """The networks of one IQ-Learn run (:func:`iq_learn_networks`).

    Attributes:
        qvalue: ``Q(s, ·)`` (discrete, ``action_value``) or ``Q(s, a)`` (continuous, ``state_action_value``).
        actor: the SAC-style actor (continuous), else ``None``.
        policy: what acts and is evaluated: ``softmax(Q/α)`` over ``qvalue``'s weights (discrete) or ``actor``.
        reward: the exportable reward holding the networks: discrete, the
            :class:`~torchrl_irl.rewards.soft_q.SoftQReward` holding ``qvalue``; continuous, the
            :class:`~torchrl_irl.rewards.soft_q.SoftQActorReward` holding ``qvalue`` and ``actor``.
        reward_spec: the JSON spec ``reward`` was built from.
    """

    qvalue: TensorDictModuleBase
    actor: TensorDictModuleBase | None
    policy: TensorDictModuleBase
    reward: TensorDictModuleBase
    reward_spec: dict


def iq_learn_networks(
    action_spec: TensorSpec, obs_dim: int, *, hidden_sizes: Sequence[int], gamma: float, alpha: float
) -> IQLearnNetworks:
    """IQ-Learn's networks for an env's action spec: a soft-Q function (discrete) or a Q-function and actor, built
    inside the exportable reward (:mod:`torchrl_irl.rewards.soft_q`) so the trained networks are what is exported."""
    hidden = list(hidden_sizes)
    if is_discrete(action_spec):
        spec = reward_network_spec(
            "SoftQReward", int(action_spec.space.n), obs_dim, gamma=gamma, alpha=alpha, hidden_sizes=hidden
        )
        reward = build_reward_network(spec)  # the Q-network lives inside the exportable reward: nothing copied
        policy = soft_q_policy(reward.qvalue, action_spec, alpha=alpha)
        return IQLearnNetworks(reward.qvalue, None, policy, reward, spec)
    low, high = action_spec.space.low.reshape(-1).tolist(), action_spec.space.high.reshape(-1).tolist()
    spec = reward_network_spec("SoftQActorReward", obs_dim, low, high, gamma=gamma, alpha=alpha, hidden_sizes=hidden)
    reward = build_reward_network(spec)  # make_actor then make_qvalue, inside: the same draws as building them here
    return IQLearnNetworks(reward.qvalue, reward.actor, reward.actor, reward, spec)


def iq_optimizer(loss: IQLearnLoss, *, critic_lr: float, actor_lr: float) -> torch.optim.Adam:
    """Adam with one parameter group per network: the Q-network at ``critic_lr``, the actor at ``actor_lr``."""
    groups = [{"params": list(loss.qvalue_network_params.values(True, True)), "lr": critic_lr}]
    if not loss.discrete:
        groups.append({"params": list(loss.actor_network_params.values(True, True)), "lr": actor_lr})
    return torch.optim.Adam(groups)


def export_iq_reward(
    run_dir: str | Path, nets: IQLearnNetworks, demos: TensorDictBase, *, env_id: str, steps: int, seed: int
) -> Path:
    """Write the recovered reward ``r_Q = Q(s, a) − γ (1 − terminated) V(s')`` to ``<run_dir>/reward/``.

    Discrete actions: ``V(s') = α logsumexp Q(s', ·)/α``, a function of the Q-network alone
    (:class:`~torchrl_irl.rewards.soft_q.SoftQReward`); continuous: ``V(s') = E_π[Q(s', a') − α log π(a'|s')]``
    averaged over the fixed draws of :class:`~torchrl_irl.rewards.soft_q.SoftQActorReward` (Q-network and actor).
    Either loads back with ``LearnedReward.from_run`` (form ``"f"``). Returns the directory written.
    """
    probe_idx = torch.linspace(0, demos.shape[0] - 1, min(64, demos.shape[0])).long()
    probe = demos[probe_idx].select("observation", "action", ("next", "observation"), ("next", "terminated"))
    reward = LearnedReward(nets.reward, form="f", in_key=IQ_REWARD_KEY, normalize="none")
    value = "α·logsumexp Q(s',·)/α" if nets.actor is None else "E_π[Q(s',a') − α log π(a'|s')] (fixed draws)"
    described = f"IQ-Learn recovered reward Q(s,a) - γ(1-terminated)·{value} on {env_id}, seed {seed}"
    return export_reward(
        Path(run_dir) / REWARD_DIR,
        reward,
        network_spec=nets.reward_spec,
        description=described,
        probe=probe.cpu(),
        env_id=env_id,
        frames=steps,
    )


def _reward_keys(td: TensorDictBase) -> list:
    """Every key whose leaf name ends in ``reward`` (``("next", "reward")``, ``episode_reward``, ...)."""
    return [k for k in td.keys(True, True) if (k if isinstance(k, str) else k[-1]).endswith("reward")]


class IQLearnUpdate:
    """One gradient step of IQ-Learn: critic terms (+ SAC-style actor loss), one optimiser, a soft target update.

    ``total = loss_softq + loss_value + loss_chi2 (+ loss_actor + loss_bc)``: the critic terms reach the Q-network
    only and the actor's terms the actor only (:class:`~torchrl_irl.objectives.IQLearnLoss`), so one optimiser with a
    parameter group per network applies each network's own step size. A non-finite total skips the step, counts it
    and leaves the parameters unchanged (:class:`~torchrl_irl.trainers.updates.NonFiniteGuard`).

    Args:
        loss: the IQ-Learn loss (``reduction="mean"``).
        optimizer: over ``loss.parameters()``.
        target_update: the loss's ``SoftUpdate``, or ``None`` (``use_target_network=False``).

    Keyword Args:
        fast_path: step with :class:`~torchrl_irl.trainers.backprop_iq.WrittenOutIQLearn` (the same objective and
            update on plain tensors, tested against ``IQLearnLoss`` on whole updates) where it covers the loss,
            optimiser and updater (continuous actions); elsewhere ``IQLearnLoss``, with one log line saying why.
    """

    def __init__(
        self,
        loss: IQLearnLoss,
        optimizer: torch.optim.Optimizer,
        target_update: SoftUpdate | None,
        *,
        fast_path: bool = False,
    ) -> None:
        if loss.reduction != "mean":
            raise ValueError(f"IQLearnUpdate: expected IQLearnLoss(reduction='mean'), got {loss.reduction!r}.")
        if loss.use_target_network and target_update is None:
            raise ValueError(
                "IQLearnUpdate: the loss bootstraps from a target network; pass SoftUpdate(loss, tau=...)."
            )
        self.loss, self.optimizer, self.target_update = loss, optimizer, target_update
        self.guard = NonFiniteGuard("IQ-Learn")
        self.fast: WrittenOutIQLearn | None = None
        if fast_path:
            reason = WrittenOutIQLearn.unsupported(loss, optimizer, target_update)
            if reason is None:
                self.fast = WrittenOutIQLearn(loss, optimizer, target_update)
            else:
                logger.info("IQLearnUpdate: the written-out IQ-Learn step is off (%s); stepping IQLearnLoss.", reason)

    def step(self, batch: TensorDictBase) -> dict[str, float]:
        if self.fast is not None:
            return self._fast_step(batch)
        out = self.loss(batch)
        critic = sum(out[k] for k in CRITIC_TERMS)
        total = critic + sum(out[k] for k in ACTOR_TERMS if k in out.keys())
        if self.guard.ok(total):
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            self.optimizer.step()
            if self.target_update is not None:
                self.target_update.step()
        metrics = {f"train/{k}": float(v.detach()) for k, v in out.items() if v.numel() == 1}
        metrics["train/loss_critic"] = float(critic.detach())
        return metrics

    @torch.no_grad()
    def _fast_step(self, batch: TensorDictBase) -> dict[str, float]:
        total, diag = self.fast.compute(self.fast.batch_tensors(batch))
        if self.guard.ok(total):
            self.fast.apply()
        values = torch.stack(list(diag.values())).tolist()  # one conversion for all the logged scalars
        return {f"train/{k}": v for k, v in zip(diag, values, strict=True)}

    def state_dict(self) -> dict[str, int]:
        return self.guard.state_dict()

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.guard.load_state_dict(state)


class IQLearnTrainer(Trainer):
    """IQ-Learn, offline or online, in the one trainer shape.

    * **offline** (``make_collector=None``): a step is one gradient step on ``batch_size`` expert transitions drawn
      uniformly with ``generator``; ``num_steps`` steps in all.
    * **online**: a step is an env frame. ``make_collector(remaining_frames)`` builds the collector (after a
      resume, for what is left); each batch goes into ``agent_replay``; from ``init_random_frames`` on, every
      batch of ``n`` frames is followed by ``round(n · utd_ratio)`` gradient steps, each on ``batch_size`` expert
      transitions and one agent replay sample (the loss's ``expert`` and ``agent`` groups, the paper's 1:1 mix).

    The hooks (:class:`~torchrl_irl.trainers.base.TrainerHooks`) run every ``log_interval`` gradient steps offline
    and after every collected batch online; evaluation is due at multiples of ``hooks.eval_interval`` steps.

    Resume: offline, ``k`` steps + checkpoint + resume + ``k`` steps equals ``2k`` uninterrupted steps bit for bit
    (networks, target, optimiser, sampler and RNG are checkpointed; ``tests/recipes/iq_learn/test_iq_learn_recipe.py``).
    Online, the replay, counters and RNG are restored, but TorchRL's ``Collector`` starts a fresh episode in a
    freshly seeded env, so a resumed online run continues correctly without equalling the uninterrupted one.

    Args:
        update: :class:`IQLearnUpdate`.
        expert: the demonstrations (validated, normalised as the networks read them; their reward never read).

    Keyword Args:
        num_steps: offline: gradient steps; online: env frames of the whole run.
        batch_size: expert rows per gradient step.
        generator: the expert sampler's RNG (checkpointed by the caller).
        log_interval: offline: gradient steps between hook calls.
        make_collector, agent_replay, init_random_frames, utd_ratio: online only (see above).
        hooks, state: see :class:`~torchrl_irl.trainers.base.Trainer`.

    Why 12 constructor parameters: the trainer takes its parts as keyword arguments, and the offline and online
    loops share one constructor (four of them are the online loop's collector, replay, warm-up and update ratio).
    """

    def __init__(
        self,
        update: IQLearnUpdate,
        expert: TensorDictBase,
        *,
        num_steps: int,
        batch_size: int,
        generator: torch.Generator | None = None,
        log_interval: int = 100,
        make_collector: Callable[[int], Iterable[TensorDictBase]] | None = None,
        agent_replay: ReplayBuffer | None = None,
        init_random_frames: int = 0,
        utd_ratio: float = 1.0,
        hooks: TrainerHooks | None = None,
        state: TrainerState | None = None,
    ) -> None:
        super().__init__(hooks=hooks, state=state)
        check_batch_size(expert, batch_size, key="batch_size")
        if (make_collector is None) != (agent_replay is None):
            raise ValueError(
                "IQLearnTrainer: online training needs both make_collector and agent_replay, offline neither; got "
                f"make_collector={'set' if make_collector else None}, agent_replay={'set' if agent_replay else None}."
            )
        if num_steps < 1 or log_interval < 1 or utd_ratio <= 0:
            raise ValueError(
                f"IQLearnTrainer: expected num_steps >= 1, log_interval >= 1, utd_ratio > 0; got {num_steps}, "
                f"{log_interval}, {utd_ratio}."
            )
        self.update, self.expert, self.num_steps, self.batch_size = update, expert, num_steps, batch_size
        self.generator, self.log_interval = generator, log_interval
        self.make_collector, self.agent_replay = make_collector, agent_replay
        self.init_random_frames, self.utd_ratio = init_random_frames, utd_ratio
        self.online = make_collector is not None
        self.unit = "frames" if self.online else "gradient steps"
        self.gradient_steps = 0

    def state_dict(self) -> dict:
        return {**super().state_dict(), "gradient_steps": self.gradient_steps, "update": self.update.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        state = dict(state)
        self.gradient_steps = int(state.pop("gradient_steps", 0))
        self.update.load_state_dict(state.pop("update", self.update.state_dict()))
        super().load_state_dict(state)

    def _expert_batch(self) -> TensorDictBase:
        idx = torch.randint(0, self.expert.shape[0], (self.batch_size,), generator=self.generator)
        return self.expert[idx]

    def _gradient_step(self) -> dict[str, float]:
        batch = TensorDict(expert=self._expert_batch())
        if self.online:
            batch["agent"] = self.agent_replay.sample().to(self.expert.device)
        self.gradient_steps += 1
        return self.update.step(batch)

    def train(self) -> TrainResult:
        """Train from ``state.step`` to ``num_steps``."""
        pbar = tqdm(total=self.num_steps, initial=self.state.step, desc="iq_learn", disable=not self.hooks.progress)
        try:
            stopped = self._train_online(pbar) if self.online else self._train_offline(pbar)
        finally:
            pbar.close()
        if stopped:
            logger.info("IQ-Learn stopped by a callback at step %d", self.state.step)
        return self.finish(gradient_steps=self.gradient_steps, skipped_steps=self.update.guard.skipped)

    def _train_offline(self, pbar: tqdm) -> bool:
        st = self.state
        last = st.step
        while st.step < self.num_steps:
            metrics = self._gradient_step()
            st.step += 1
            pbar.update(1)
            if st.step % self.log_interval == 0 or st.step == self.num_steps:
                if self.end_step(last, metrics):
                    return True
                last = st.step
        return False

    def _train_online(self, pbar: tqdm) -> bool:
        st = self.state
        remaining = self.num_steps - st.step
        if remaining <= 0:
            return False
        collector = self.make_collector(remaining)
        try:
            for batch in collector:
                last, n = st.step, batch.numel()
                flat = batch.reshape(-1)
                # the env reward (and its running sum) never enters the replay: IQ-Learn's reward is its Q-function's
                self.agent_replay.extend(flat.exclude(*_reward_keys(flat)))
                st.step += n
                pbar.update(n)
                metrics: dict[str, float] = {}
                done = flat.get(("next", "done")).reshape(-1)
                if done.any() and ("next", "episode_reward") in flat.keys(True):
                    metrics["train/episode_return"] = float(
                        flat.get(("next", "episode_reward")).reshape(-1)[done].mean()
                    )
                if st.step >= self.init_random_frames:
                    for _ in range(max(1, round(n * self.utd_ratio))):
                        metrics.update(self._gradient_step())
                metrics["train/gradient_steps"] = self.gradient_steps
                if self.end_step(last, metrics) or st.step >= self.num_steps:
                    return st.step < self.num_steps
        finally:
            shutdown = getattr(collector, "shutdown", None)
            if shutdown is not None:
                shutdown()
        return False
