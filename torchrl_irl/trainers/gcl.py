r"""Guided Cost Learning's cost step and helpers, plugged into the shared adversarial loop.

Finn, Levine & Abbeel (2016), "Guided Cost Learning", arXiv:1603.00448. Algorithm 1 is the same loop as
GAIL/AIRL with a different reward-learning step, so the recipe reuses
:class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer` (collect → *reward update* → relabel → GAE →
policy update, evaluation, logging, checkpoints) and passes :class:`GCLCostUpdate` as its reward update::

    batch k from q_k ──▶ GCLCostUpdate: register q_k in D_samp (SampleBank), add the episodes batch k completed
                          (TrajectoryAssembler), then K steps of Algorithm 2 on GCLCostLoss
                     ──▶ LearnedReward(CostReward(cost)): r = −c_θ(x, u) − α·log π(u|x)
                     ──▶ GAE ──▶ PPO/TRPO step: q_k → q_{k+1} (entropy-regularised RL on −c_θ)

:func:`fit_demo_density` fits the rough demonstration density ``d̂`` of the background mixture (and, with
``init_policy=bc``, the initial sampler: Algorithm 1, line 1 "from demonstrations"). :func:`make_cost_update`
builds the cost step from its typed group (:class:`~torchrl_irl.config.gcl.CostConfig`) and
:func:`cost_reward_recovery` scores the learned cost against the env reward on episodes never trained on.
"""

from __future__ import annotations

import copy
import logging
import math
from collections import defaultdict

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential

from torchrl_irl.config.gcl import CostConfig, CostRewardConfig, SampleWeightsConfig
from torchrl_irl.data import num_episodes, select_episodes
from torchrl_irl.data.demos import EPISODE_KEY
from torchrl_irl.data.trajectories import TrajectoryAssembler
from torchrl_irl.devices import to_device
from torchrl_irl.envs import ObsNormStats
from torchrl_irl.metrics import collect_random_transitions, reward_fn_from_module, reward_recovery
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.objectives.gcl import GCLCostLoss
from torchrl_irl.rewards.artefact import reward_network_spec
from torchrl_irl.rewards.cost import GCL_REWARD_KEY, CostReward
from torchrl_irl.rewards.transform import LearnedReward
from torchrl_irl.trainers.gcl_controllers import ControllerBank
from torchrl_irl.trainers.gcl_samples import SampleBank

logger = logging.getLogger(__name__)

__all__ = [
    "FitFlag",
    "GCLCostUpdate",
    "cost_reward_recovery",
    "fit_demo_density",
    "make_cost_reward",
    "make_cost_update",
    "make_demo_density",
    "sample_bank_capacity",
    "split_heldout",
]


class FitFlag:
    """Checkpointed flag: whether the demo density was fitted (a resumed run restores it instead of refitting)."""

    def __init__(self) -> None:
        self.fitted = False

    def state_dict(self) -> dict[str, bool]:
        return {"fitted": self.fitted}

    def load_state_dict(self, state: dict[str, bool]) -> None:
        self.fitted = bool(state["fitted"])


def fit_demo_density(
    actor: ProbabilisticTensorDictSequential,
    demos: TensorDictBase,
    *,
    num_steps: int,
    batch_size: int,
    lr: float = 1e-3,
    seed: int = 0,
    entropy_coeff: float = 1e-3,
) -> ProbabilisticTensorDictSequential:
    """A rough density of the demonstrations: a copy of ``actor`` fitted by behavioural cloning (max-likelihood).

    ``d̂(τ) = Π_t π̂(u_t|x_t)`` is the demo component of GCL's background mixture (the expert's own density is
    unknown). Runs under a forked global RNG seeded with ``seed``, so a run's randomness is not perturbed and the
    fit is reproducible.

    Args:
        actor: the architecture to copy (not modified).
        demos: flat transitions with the actor's ``in_keys`` and ``action``.

    Keyword Args:
        num_steps: gradient steps (Adam, ``lr``).
        batch_size: transitions per step (drawn with replacement).
        lr: learning rate.
        seed: seeds the draws.
        entropy_coeff: BC entropy bonus (keeps the density from collapsing onto deterministic demo actions).

    Returns:
        The fitted actor, in eval mode, with gradients off.
    """
    if num_steps < 0 or batch_size < 1:
        raise ValueError(f"demo_density_steps / batch size: expected >= 0 and >= 1, got {num_steps}, {batch_size}.")
    density = copy.deepcopy(actor)
    loss = BehaviorCloningLoss(density, loss_type="auto", entropy_coeff=entropy_coeff)
    optim = torch.optim.Adam(loss.parameters(), lr=lr)
    data = demos.select(*density.in_keys, "action")
    n = data.shape[0]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for _ in range(num_steps):
            out = loss(data[torch.randint(n, (batch_size,))])
            total = out["loss_bc"] + out["loss_entropy"] + out["loss_l2"]
            optim.zero_grad(set_to_none=True)
            total.backward()
            optim.step()
    density.eval()
    for p in density.parameters():
        p.requires_grad_(False)
    return density


def _mean(values: list[torch.Tensor]) -> float:
    return float(torch.stack([v.float() for v in values]).mean()) if values else math.nan


class GCLCostUpdate:
    """Algorithm 1 lines 3-5 and Algorithm 2 (Finn et al., 2016): grow ``D_samp``, then ``K`` cost steps.

    Called once per collected batch (by :class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer` in place of
    its discriminator update, *before* the policy update, so the actor is still ``q_k``, the policy that collected
    the batch):

    1. ``bank.register_policy()`` -- ``q_k`` joins the mixture; stored trajectories and demos are scored under it;
    2. the episodes the batch completed (``assembler``) join ``D_samp`` with their recorded ``log q``;
    3. ``num_updates`` times: a demo batch (``demo_batch_size`` demonstrations, uniform, without replacement) and
       a background batch (``sample_batch_size`` draws from ``D_samp``, uniform, with replacement -- i.i.d. from
       the mixture) with their mixture ``log q`` (``bank.background_log_q``); one optimiser step on
       ``loss_ioc (+ loss_lcr + loss_mono)``.

    Args:
        loss: the :class:`~torchrl_irl.objectives.gcl.GCLCostLoss`.
        optimizer: over ``loss.parameters()``.
        bank: ``D_samp`` (:class:`~torchrl_irl.trainers.gcl_samples.SampleBank`, or
            :class:`~torchrl_irl.trainers.gcl_controllers.ControllerBank` for the iLQR sampler); its ``demos``
            are the demo trajectories.
        assembler: turns batches into whole trajectories; ``None`` when the caller grows the bank itself and
            calls :meth:`cost_steps` (the iLQR sampler).

    Keyword Args:
        num_updates: ``K``, cost steps per batch.
        demo_batch_size: demonstrations per step (at most the number of demos).
        sample_batch_size: background trajectories drawn from ``D_samp`` per step.
        max_grad_norm: clip the cost gradient norm (``None``: no clipping).
        generator: random source of the demo and background draws (checkpoint it).

    The ``expert`` argument of ``__call__`` (the trainer's flat demos) is not read: the demonstrations enter as
    the bank's trajectories.
    """

    def __init__(
        self,
        loss: GCLCostLoss,
        optimizer: torch.optim.Optimizer,
        bank: SampleBank | ControllerBank,
        assembler: TrajectoryAssembler | None,
        *,
        num_updates: int,
        demo_batch_size: int,
        sample_batch_size: int,
        max_grad_norm: float | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        n_demo = bank.demos.shape[0]
        if num_updates < 0:
            raise ValueError(f"num_cost_updates: expected >= 0, got {num_updates}.")
        if not 1 <= demo_batch_size <= n_demo:
            raise ValueError(
                f"demo_batch_size: expected 1 <= demo_batch_size <= {n_demo} (the demonstrations), got "
                f"{demo_batch_size}. Lower demo_batch_size or raise num_demos."
            )
        if sample_batch_size < 1:
            raise ValueError(f"sample_batch_size: expected >= 1 trajectories, got {sample_batch_size}.")
        if assembler is not None and assembler.horizon != bank.horizon:
            raise ValueError(f"assembler horizon {assembler.horizon} != demo horizon {bank.horizon}.")
        self.loss = loss
        self.optimizer = optimizer
        self.bank = bank
        self.assembler = assembler
        self.num_updates = int(num_updates)
        self.demo_batch_size = int(demo_batch_size)
        self.sample_batch_size = int(sample_batch_size)
        self.max_grad_norm = max_grad_norm
        self.generator = generator
        self.params = [p for p in loss.parameters() if p.requires_grad]

    def background_batch(self) -> TensorDict:
        """One Algorithm 2 input: ``TensorDict(demo=[b_d, H], samples=[b_s, H])`` with the mixture ``log_q``."""
        bank, g = self.bank, self.generator
        n_demo = bank.demos.shape[0]
        demo_idx = torch.randperm(n_demo, generator=g)[: self.demo_batch_size]
        samp_idx = torch.randint(len(bank), (self.sample_batch_size,), generator=g)
        log_q_s, log_q_d = bank.background_log_q(
            samp_idx, num_demos=self.demo_batch_size, append_demos=self.loss.append_demos
        )
        keys = self.loss.tensor_keys
        demo = bank.demos[demo_idx].clone()
        demo.set(keys.log_q, log_q_d[demo_idx].unsqueeze(-1).expand(*demo.shape).clone())
        samples = to_device(bank.trajectories(samp_idx), bank.demos.device)  # the bank stores on the CPU
        samples.set(keys.log_q, log_q_s.unsqueeze(-1).expand(*samples.shape).clone())
        # log_q is per trajectory; stored per step ([n, H], constant along H) to live in the [n, H] TensorDicts.
        return TensorDict({keys.demo: demo, keys.samples: samples})

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        if self.assembler is None:
            raise RuntimeError(
                "GCLCostUpdate: built without an assembler; grow the bank yourself and call cost_steps()."
            )
        self.bank.register_policy()
        new = self.assembler.add(batch)
        if new is not None:
            self.bank.extend(*new)
        metrics = self.cost_steps()
        metrics["samples/new_trajectories"] = float(0 if new is None else new[0].shape[0])
        return metrics

    def cost_steps(self) -> dict[str, float]:
        """The ``num_updates`` steps of Algorithm 2 on the bank as it is (lines 2-5 of ``__call__`` done)."""
        metrics: dict[str, float] = dict(self.bank.stats())
        if len(self.bank) == 0:
            logger.info("GCL: no complete episode in D_samp yet; cost update skipped.")
            metrics["cost/skipped_updates"] = 1.0
            return metrics
        logs: dict[str, list] = defaultdict(list)
        for _ in range(self.num_updates):
            out = self.loss(self.background_batch())
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            if not torch.isfinite(total):
                raise FloatingPointError(
                    f"GCL cost loss is not finite ({float(total)}); check the demos and samples for NaN/inf inputs or "
                    "lower cost_lr."
                )
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm is not None:
                logs["grad_norm"].append(torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm).detach())
            self.optimizer.step()
            for k, v in out.items():
                logs[k].append(v.detach())
        metrics.update({f"cost/{k}": _mean(v) for k, v in logs.items()})
        return metrics


def make_demo_density(
    w: SampleWeightsConfig,
    init_policy: str,
    actor: ProbabilisticTensorDictSequential,
    demos: TensorDictBase,
    *,
    seed: int,
) -> tuple[FitFlag, ProbabilisticTensorDictSequential | None]:
    """The rough demo density d̂ (:func:`fit_demo_density`, seeded ``seed + 3``) where ``w.demo_density="bc"`` or
    ``init_policy="bc"`` needs it, else ``None``; with ``init_policy="bc"`` the sampler starts from it (Algorithm 1,
    line 1: ``actor`` gets its weights). The :class:`FitFlag` is checkpointed beside it."""
    density_fit, density = FitFlag(), None
    if w.demo_density == "bc" or init_policy == "bc":
        steps, batch = w.demo_density_steps, w.demo_density_batch_size
        density = fit_demo_density(actor, demos, num_steps=steps, batch_size=batch, seed=seed + 3)
        density_fit.fitted = True
        if init_policy == "bc":
            actor.load_state_dict(density.state_dict())
    return density_fit, density


def make_cost_reward(
    r: CostRewardConfig,
    cost: torch.nn.Module,
    cost_spec: dict,
    *,
    horizon: int,
    discount: float,
    device: torch.device | str | None = None,
) -> tuple[LearnedReward, dict]:
    """The sampler's reward ``r = −c − α·log π`` (:class:`~torchrl_irl.rewards.cost.CostReward` with
    ``α = r.entropy_weight``, the absorbing tail of length ``horizon`` on terminations when
    ``r.absorbing_state``) inside a :class:`LearnedReward` (``r.normalize``, ``r.clip``), and the spec it is
    exported with (``CostReward`` over ``cost_spec``)."""
    view_args = {"entropy_weight": r.entropy_weight, "discount": discount}
    view_args["horizon"] = horizon if r.absorbing_state else None
    reward_view = to_device(CostReward(cost, **view_args), device)
    reward = LearnedReward(reward_view, form="f", in_key=GCL_REWARD_KEY, normalize=r.normalize, clip=r.clip)
    return to_device(reward, device), reward_network_spec("CostReward", inner=cost_spec, **view_args)


def make_cost_update(
    cfg: CostConfig,
    cost: torch.nn.Module,
    bank: SampleBank | ControllerBank,
    assembler: TrajectoryAssembler | None,
    *,
    seed: int,
    device: torch.device | str | None = None,
) -> tuple[GCLCostLoss, torch.optim.Optimizer, torch.Generator, GCLCostUpdate]:
    """GCL's cost step configured by ``cfg``: ``(GCLCostLoss, its Adam, the draws' generator, GCLCostUpdate)``.

    ``assembler`` cuts a policy sampler's batches into trajectories (``None``: the caller adds whole ones, as the
    iLQR sampler does); ``device`` is where the loss goes (``None``: left where ``cost`` is); the generator is
    seeded with ``seed + 1``.
    """
    loss = GCLCostLoss(
        cost,
        append_demos=cfg.append_demos,
        lcr_weight=cfg.lcr_weight,
        mono_weight=cfg.mono_weight,
        mono_offset=cfg.mono_offset,
    )
    if device is not None:
        to_device(loss, device)
    optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    generator = torch.Generator().manual_seed(seed + 1)
    update = GCLCostUpdate(
        loss,
        optimizer,
        bank,
        assembler,
        num_updates=cfg.num_updates,
        demo_batch_size=cfg.demo_batch_size,
        sample_batch_size=cfg.sample_batch_size,
        max_grad_norm=cfg.max_grad_norm,
        generator=generator,
    )
    return loss, optimizer, generator, update


def cost_reward_recovery(
    cost: torch.nn.Module,
    obs_norm: ObsNormStats,
    heldout: TensorDictBase | None,
    *,
    env_id: str,
    random_episodes: int,
    seed: int,
    horizon: int | None = None,
) -> dict[str, float]:
    """Pearson/Spearman of −c_θ vs the env reward on held-out expert and random episodes (never trained on).

    ``horizon`` (variable-horizon runs): episode returns over the same H steps as the cost loss's trajectories,
    the steps after a termination priced at the learned absorbing cost. Random episodes are seeded from
    ``seed + 30_000``.
    """
    sources = {}
    if heldout is not None:
        sources["expert"] = obs_norm.apply(heldout.clone())
    if random_episodes:
        sources["random"] = obs_norm.apply(collect_random_transitions(env_id, random_episodes, seed=seed + 30_000))
    if not sources:
        return {}
    absorbing = (
        {} if horizon is None else {"absorbing_reward": -float(cost.absorbing_cost.detach()), "horizon": horizon}
    )
    return reward_recovery(reward_fn_from_module(cost, "cost", transform=lambda c: -c), sources, **absorbing)


def split_heldout(
    demos: TensorDictBase, num_demos: int, heldout_demos: int, *, env_id: str
) -> tuple[TensorDictBase, TensorDictBase | None]:
    """The first ``num_demos`` episodes (training) and the last ``heldout_demos`` (the reward metric only, never
    trained on; ``None`` when 0).

    Raises:
        ValueError: the two overlap (their sum exceeds the episodes there are).
    """
    available = num_episodes(demos)
    if num_demos + heldout_demos > available:
        raise ValueError(
            f"num_demos ({num_demos}) + heldout_demos ({heldout_demos}) exceeds the {available} shipped episodes of "
            f"{env_id}; held-out episodes must never be trained on. Lower one of them."
        )
    ids = torch.unique(demos[EPISODE_KEY])
    heldout = demos[torch.isin(demos[EPISODE_KEY], ids[available - heldout_demos :])] if heldout_demos else None
    return select_episodes(demos, num_demos), heldout


#: the most real steps :func:`sample_bank_capacity` reserves up front; a longer run's bank doubles as it fills
SAMPLE_BANK_MAX_INITIAL_STEPS = 1 << 20


def sample_bank_capacity(frames_per_batch: int, num_envs: int, total_frames: int, horizon: int) -> int:
    """Real steps ``D_samp`` reserves up front: every step the run collects (a stored trajectory holds at most the
    steps collected for it), at least one horizon, at most :data:`SAMPLE_BANK_MAX_INITIAL_STEPS`."""
    collected = frames_per_batch * math.ceil(total_frames / frames_per_batch) + num_envs * horizon
    return max(horizon, min(collected, SAMPLE_BANK_MAX_INITIAL_STEPS))
