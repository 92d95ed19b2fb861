"""DAgger's parts: the round's labelled rollouts, the BC fit on the aggregated set, validation, the policy archive.

:class:`RoundRollouts` collects one round with the β-mixture (TorchRL's ``Collector``, or ``MultiSyncCollector``
over worker processes) and the expert's labels; :class:`BCFit` retrains on D with
:class:`~torchrl_irl.trainers.bc.BCTrainer`; :func:`validate_policy` scores a round's policy on its own states;
:class:`PolicyArchive` keeps every round's weights. :class:`~torchrl_irl.trainers.dagger.DAggerTrainer` joins them.
"""

from __future__ import annotations

import copy
import functools
import logging
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, ExplorationType

from torchrl_irl.dagger.aggregate import AggregatedDataset
from torchrl_irl.dagger.mixture import MixturePolicy
from torchrl_irl.dagger.relabel import ExpertRelabel
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.data.demos import episode_returns
from torchrl_irl.devices import module_device, to_device
from torchrl_irl.distributed import make_multisync_collector
from torchrl_irl.envs import episode_seed
from torchrl_irl.eval import normalized_score
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.trainers.base import Trainer, TrainerHooks
from torchrl_irl.trainers.bc import BCTrainer

logger = logging.getLogger(__name__)

__all__ = [
    "DAGGER_COLLECTORS",
    "BCFit",
    "PolicyArchive",
    "RoundLog",
    "RoundRollouts",
    "SavePolicies",
    "agreement_rate",
    "round_history",
    "validate_policy",
]

#: The ``collector=`` choices that fit DAgger's rollouts (see :class:`RoundRollouts`).
DAGGER_COLLECTORS = ("torchrl", "multisync")


class PolicyArchive:
    """Every round's learner weights, ``{round: state_dict}`` (DAgger returns the best of them, not the last).

    Also keeps the learner's initial weights (:attr:`initial`) for ``warm_start=False`` re-initialisation.
    """

    def __init__(self) -> None:
        self.weights: dict[int, dict[str, torch.Tensor]] = {}
        self.initial: dict[str, torch.Tensor] | None = None

    @staticmethod
    def _copy(module_or_state: torch.nn.Module | dict) -> dict[str, torch.Tensor]:
        state = module_or_state.state_dict() if isinstance(module_or_state, torch.nn.Module) else module_or_state
        return {k: v.detach().clone() for k, v in state.items()}

    def add(self, round_index: int, module: torch.nn.Module) -> None:
        self.weights[int(round_index)] = self._copy(module)

    def load_into(self, round_index: int, module: torch.nn.Module) -> torch.nn.Module:
        if round_index not in self.weights:
            raise KeyError(f"round_index: no policy stored for round {round_index}; stored: {sorted(self.weights)}.")
        module.load_state_dict(self.weights[round_index])
        return module

    def save(self, directory: str | Path) -> list[Path]:
        """Write ``round_<i>.pt`` (weights only, ``torch.load(..., weights_only=True)``) for every round."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for i, state in sorted(self.weights.items()):
            path = directory / f"round_{i:03d}.pt"
            tmp = path.with_suffix(".pt.tmp")
            torch.save({k: v.cpu() for k, v in state.items()}, tmp)  # device-agnostic files
            tmp.replace(path)
            paths.append(path)
        return paths

    def state_dict(self) -> dict:
        out: dict = {"rounds": {str(k): v for k, v in self.weights.items()}}
        if self.initial is not None:
            out["initial"] = self.initial
        return out

    def load_state_dict(self, state: dict) -> None:
        self.weights = {int(k): self._copy(v) for k, v in state["rounds"].items()}
        self.initial = self._copy(state["initial"]) if "initial" in state else None

    def __len__(self) -> int:
        return len(self.weights)


def agreement_rate(
    learner_action: torch.Tensor,
    expert_action: torch.Tensor,
    *,
    discrete: bool,
    low: torch.Tensor | None = None,
    high: torch.Tensor | None = None,
    tol: float = 0.05,
) -> float:
    """Fraction of states where the learner's action agrees with the expert's.

    Discrete actions agree when equal (indices, or argmax of one-hot). Continuous actions agree when every
    dimension is within ``tol`` of the action range ``high − low`` (default 5%; absolute ``tol`` without
    bounds).
    """
    if learner_action.shape != expert_action.shape:
        raise ValueError(
            f"agreement_rate: learner actions {tuple(learner_action.shape)} and expert actions "
            f"{tuple(expert_action.shape)} must have the same shape."
        )
    if learner_action.numel() == 0:
        return float("nan")
    if discrete:
        if learner_action.is_floating_point():  # one-hot
            return float((learner_action.argmax(-1) == expert_action.argmax(-1)).float().mean())
        n = learner_action.shape[0]
        return float((learner_action == expert_action).reshape(n, -1).all(-1).float().mean())
    diff = (learner_action - expert_action).abs()
    if low is not None and high is not None:
        diff = diff / (high - low).to(diff)
    n = diff.shape[0]
    return float((diff.reshape(n, -1) <= tol).all(-1).float().mean())


@torch.no_grad()
def validate_policy(
    policy: TensorDictModuleBase,
    env: EnvBase,
    relabel: ExpertRelabel,
    *,
    num_episodes: int,
    max_steps: int,
    seed: int,
    discrete: bool,
    action_low: torch.Tensor | None = None,
    action_high: torch.Tensor | None = None,
    agreement_tol: float = 0.05,
    expert_return: float | None = None,
    random_return: float | None = None,
) -> dict[str, float]:
    """Roll ``policy`` (deterministic) for ``num_episodes`` episodes and measure it against the expert.

    Why 12 parameters: it forwards the typed settings of one choice to the builder that uses them, by keyword.

    Returns ``return`` (mean env return), ``return_std``, ``episode_length``, ``normalized_score`` (when the
    expert and random returns are given), ``agreement`` (fraction of the policy's *own* states where it acts as
    the expert would, the quantity DAgger's guarantee is about) and ``action_mse`` (continuous actions).
    The same ``seed`` every call gives every round the same start states (a paired comparison).
    """
    eps = rollout_episodes(policy, env, num_episodes, max_steps=max_steps, seed=seed)
    returns = episode_returns(eps)
    labels = relabel.label(eps)
    out = {
        "return": float(returns.mean()),
        "return_std": float(returns.std(unbiased=False)) if returns.numel() > 1 else 0.0,
        "episode_length": eps.shape[0] / num_episodes,
        "agreement": agreement_rate(
            eps["action"], labels, discrete=discrete, low=action_low, high=action_high, tol=agreement_tol
        ),
    }
    if not discrete:
        out["action_mse"] = float((eps["action"] - labels).pow(2).reshape(eps.shape[0], -1).sum(-1).mean())
    if expert_return is not None and random_return is not None:
        out["normalized_score"] = normalized_score(out["return"], expert_return, random_return)
    return out


class RoundRollouts:
    """One DAgger round's data: ``frames_per_round`` steps of the β-mixture, each labelled by the expert.

    ``kind="torchrl"`` runs TorchRL's ``Collector`` on ``env`` in this process (round ``i`` seeds it with
    ``seed + i``); ``kind="multisync"`` runs TorchRL's ``MultiSyncCollector`` over ``num_workers`` processes,
    worker ``w`` stepping ``env_fn(seed=seed + i + 10_000·w)`` with its own copy of the β-mixture (the learner as
    it is at the round's start, its coins seeded from ``(seed + i, w)``); the expert labels the gathered batch here
    (``relabel`` is the collector's ``postproc``: one expert call per batch). The other collector choices do not
    fit: ``lean`` steps a :class:`~torchrl_irl.modules.TensorActor`, not a mixture with an expert; ``async`` would
    collect with the previous round's learner; ``ray`` is not wired for DAgger.

    Args:
        relabel: ``ExpertRelabel(expert)``.

    Keyword Args:
        frames_per_round: env steps per round.
        frames_per_batch: steps per collector batch (a divisor of ``frames_per_round``; ``None``: one batch).
        kind: :data:`DAGGER_COLLECTORS`.
        env: the env the mixture acts in (``kind="torchrl"``).
        env_fn: ``env_fn(seed=...)`` builds one worker's env, picklable (``kind="multisync"``).
        num_workers: worker processes (``kind="multisync"``).
        seed: the rollouts' base seed.
    """

    def __init__(
        self,
        relabel: ExpertRelabel,
        *,
        frames_per_round: int,
        frames_per_batch: int | None = None,
        kind: str = "torchrl",
        env: EnvBase | None = None,
        env_fn: Callable[..., EnvBase] | None = None,
        num_workers: int = 1,
        seed: int = 0,
    ) -> None:
        if frames_per_round < 1:
            raise ValueError(f"frames_per_round: expected >= 1, got {frames_per_round}.")
        frames_per_batch = frames_per_round if frames_per_batch is None else frames_per_batch
        if frames_per_batch < 1 or frames_per_round % frames_per_batch:
            raise ValueError(
                f"frames_per_batch: expected a divisor of frames_per_round={frames_per_round}, got {frames_per_batch}."
            )
        if kind not in DAGGER_COLLECTORS:
            raise ValueError(
                f"collector: DAgger's rollouts run through one of {DAGGER_COLLECTORS}, got {kind!r} (lean needs a "
                "TensorActor policy, not the β-mixture; async would collect with a stale learner)."
            )
        if kind == "multisync" and (env_fn is None or num_workers < 1):
            raise ValueError(f"collector='multisync' needs env_fn and num_workers >= 1, got {env_fn}, {num_workers}.")
        if kind == "torchrl" and env is None:
            raise ValueError("collector='torchrl' needs the env the mixture acts in (env=...).")
        self.relabel, self.frames_per_round, self.frames_per_batch = relabel, frames_per_round, frames_per_batch
        self.kind, self.env, self.env_fn, self.num_workers, self.seed = kind, env, env_fn, num_workers, seed

    def __call__(self, mixture: MixturePolicy, round_index: int) -> TensorDictBase:
        seed = self.seed + round_index
        if self.kind == "multisync":
            collector = _multisync_rollouts(
                mixture, self.relabel, self.env_fn, self.num_workers, self.frames_per_batch, self.frames_per_round, seed
            )
        else:
            self.env.set_seed(seed)
            collector = Collector(
                self.env,
                _on_cpu(mixture),
                frames_per_batch=self.frames_per_batch,
                total_frames=self.frames_per_round,
                postproc=self.relabel,
                exploration_type=ExplorationType.DETERMINISTIC,
                auto_register_policy_transforms=False,
            )
        batches = [batch.reshape(-1) for batch in collector]
        collector.shutdown()
        return torch.cat(batches, 0)[: self.frames_per_round]


class _LastMetrics:
    """A BCTrainer callback keeping its last logged metrics."""

    def __init__(self) -> None:
        self.metrics: dict[str, float] = {}

    def on_step(self, trainer: Trainer, step: int, metrics: dict[str, float]) -> None:
        self.metrics = dict(metrics)


class BCFit:
    """Each DAgger round's supervised step: :class:`~torchrl_irl.trainers.bc.BCTrainer` on the whole dataset D.

    Args:
        loss: the BC loss on the learner, reading the label ``dataset.label_key``.
        optimizer: over the loss's parameters.
        dataset: the aggregated dataset.

    Keyword Args:
        batch_size: minibatch rows (a smaller dataset is drawn from in minibatches of its size, with a warning).
        warm_start: continue from the previous round's weights (``True``) or re-initialise the learner and its
            optimiser each round (``False``: "train π̂_{i+1} on D" literally).
        initial: the learner's initial weights (``warm_start=False``).
        generator: minibatch sampling generator.
    """

    def __init__(
        self,
        loss: BehaviorCloningLoss,
        optimizer: torch.optim.Optimizer,
        dataset: AggregatedDataset,
        *,
        batch_size: int,
        warm_start: bool = True,
        initial: dict[str, torch.Tensor] | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        self.loss, self.optimizer, self.dataset = loss, optimizer, dataset
        self.batch_size, self.warm_start, self.initial, self.generator = batch_size, warm_start, initial, generator
        self.scratch = copy.deepcopy(loss.actor_network)  # BCTrainer's best_actor: unused without validation

    def __call__(self, num_steps: int, round_index: int) -> dict[str, float]:
        actor = self.loss.actor_network
        if not self.warm_start and round_index > 0 and self.initial is not None:
            actor.load_state_dict(self.initial)
            self.optimizer.state.clear()
        bs = self.batch_size
        if len(self.dataset) < bs:  # the aggregated dataset grows each round: expected in the first ones
            logger.info(
                "round %d: the dataset has %d rows, fewer than batch_size=%d: minibatches of %d this round.",
                round_index,
                len(self.dataset),
                bs,
                len(self.dataset),
            )
            bs = len(self.dataset)
        last = _LastMetrics()
        BCTrainer(
            self.loss,
            to_device(self.dataset.as_tensordict(), module_device(actor)),  # once per fit (a no-op on the CPU)
            None,
            self.optimizer,
            num_steps=num_steps,
            batch_size=bs,
            best_actor=self.scratch,
            val_interval=num_steps,
            generator=self.generator,
            hooks=TrainerHooks(callbacks=[last], progress=False),
        ).train()
        return {"train/loss_bc": last.metrics.get("train/loss_bc", float("nan"))}


class SavePolicies:
    """A DAggerTrainer callback writing every round's policy (``round_<i>.pt``, weights only) to ``directory``."""

    def __init__(self, archive: PolicyArchive, directory: str | Path) -> None:
        self.archive, self.directory = archive, Path(directory)

    def on_step(self, trainer: Trainer, step: int, metrics: dict[str, float]) -> None:
        self.archive.save(self.directory)


class RoundLog:
    """The DAgger trainer's ``hooks.log``: each round's metrics at its round index (``validation/`` as ``dagger/``),
    and the validation score against the labels used so far (``by_labelled_steps/normalized_score``)."""

    def __init__(self, log: Callable[[dict[str, float], int], None]) -> None:
        self.log = log

    def __call__(self, metrics: dict[str, float], step: int) -> None:
        self.log({k.replace("validation/", "dagger/"): v for k, v in metrics.items()}, int(metrics["dagger/round"]))
        if "validation/normalized_score" in metrics:
            score = {"by_labelled_steps/normalized_score": metrics["validation/normalized_score"]}
            self.log(score, int(metrics["dagger/labelled_steps"]))


def round_history(history: list[dict[str, float]]) -> list[dict]:
    """summary.json's ``history``: one row per round from the trainer's ``state.history``."""
    return [
        {
            "round": int(h["dagger/round"]),
            "labelled_steps": int(h["dagger/labelled_steps"]),
            "dataset_size": int(h["dagger/dataset_size"]),
            "beta": h.get("dagger/beta"),
            "validation_return": h["validation/return"],
            "validation_normalized_score": h.get("validation/normalized_score"),
            "agreement": h["validation/agreement"],
            "agreement_collected": h.get("dagger/agreement_collected"),
        }
        for h in history
    ]


def _on_cpu(mixture: MixturePolicy) -> MixturePolicy:
    """``mixture`` itself when its learner is on the CPU; else a mixture over a CPU copy of the learner sharing
    ``mixture``'s generator (the envs step on the CPU; the learner's weights do not change during a round)."""
    if module_device(mixture.learner).type == "cpu":
        return mixture
    out = MixturePolicy(
        mixture.expert,
        copy.deepcopy(mixture.learner).to("cpu"),
        beta=mixture.beta,
        generator=mixture.generator,
        action_key=mixture.action_key,
        expert_acted_key=mixture.expert_acted_key,
        exploration_type=mixture.exploration_type,
    )
    return out


def _worker_mixture(mixture: MixturePolicy, coin_seed: int) -> MixturePolicy:
    """One multisync worker's β-mixture: ``mixture``'s expert and learner (its pickled copy), its own coins."""
    out = copy.copy(mixture)
    out.generator = torch.Generator().manual_seed(coin_seed)
    return out


def _multisync_rollouts(
    mixture: MixturePolicy,
    relabel: ExpertRelabel,
    env_fn: Callable[..., EnvBase],
    num_workers: int,
    frames_per_batch: int,
    frames_per_round: int,
    seed: int,
):
    """One round's rollouts over ``num_workers`` TorchRL worker processes (see :class:`RoundRollouts`)."""
    mixture = _on_cpu(mixture)
    return make_multisync_collector(
        [functools.partial(env_fn, seed=seed + 10_000 * w) for w in range(num_workers)],
        [functools.partial(_worker_mixture, mixture, episode_seed(seed, w)) for w in range(num_workers)],
        frames_per_batch=frames_per_batch,
        total_frames=frames_per_round,
        exploration_type=ExplorationType.DETERMINISTIC,
        postproc=relabel,
    )
