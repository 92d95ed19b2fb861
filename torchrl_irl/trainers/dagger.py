"""The DAgger loop: collect with the β-mixture, label with the expert, aggregate, retrain by BC, keep the best.

Ross, Gordon & Bagnell (2011), "A Reduction of Imitation Learning and Structured Prediction to No-Regret Online
Learning", arXiv:1011.0686, Algorithm 3.1::

    D ← D_0 (initial demos);  π̂_1 ← BC on D_0                      (round 0)
    for i = 1 .. N:
        π_i = β_i π* + (1 − β_i) π̂_i                                (MixturePolicy, per step)
        sample frames_per_round steps with π_i                       (TorchRL Collector)
        D_i = {(s, π*(s))}                                           (ExpertRelabel, collector postproc)
        D ← D ∪ D_i                                                  (AggregatedDataset, round recorded)
        π̂_{i+1} ← BC on D                                           (BehaviorCloningLoss + train_bc)
    return the best π̂ on validation                                  (PolicyArchive + validate)

The policy trained after round ``i`` is stored under ``i`` (so round 0 is plain BC on the initial demos, the
baseline DAgger must beat). Everything is checkpointable at round boundaries.
"""

from __future__ import annotations

import copy
import functools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type
from tqdm import tqdm

from torchrl_irl.dagger.aggregate import AggregatedDataset
from torchrl_irl.dagger.mixture import EXPERT_ACTED_KEY, MixturePolicy
from torchrl_irl.dagger.relabel import ExpertRelabel
from torchrl_irl.dagger.rollouts import rollout_episodes
from torchrl_irl.dagger.schedules import BetaSchedule
from torchrl_irl.data.demos import episode_returns
from torchrl_irl.devices import module_device, to_device
from torchrl_irl.distributed import make_multisync_collector
from torchrl_irl.envs import episode_seed
from torchrl_irl.eval import normalized_score
from torchrl_irl.objectives.bc import BehaviorCloningLoss
from torchrl_irl.trainers.bc import BCState, train_bc

logger = logging.getLogger(__name__)

__all__ = ["DAGGER_COLLECTORS", "DAggerState", "PolicyArchive", "agreement_rate", "train_dagger", "validate_policy"]

#: The ``collector=`` choices that fit DAgger's rollouts (see :func:`train_dagger`).
DAGGER_COLLECTORS = ("torchrl", "multisync")


@dataclass
class DAggerState:
    """Progress of a DAgger run (checkpointed at round boundaries).

    Attributes:
        round: last completed round (``-1``: nothing yet; ``0``: the initial BC fit).
        labelled_steps: expert labels in the dataset (initial demo transitions + every round's frames).
        best_round: round of the best policy on validation so far.
        best_score: its validation score (higher is better).
        history: one metrics dict per completed round.
    """

    round: int = -1
    labelled_steps: int = 0
    best_round: int = -1
    best_score: float = -math.inf
    history: list[dict] = field(default_factory=list)

    def state_dict(self) -> dict:
        return {
            "round": self.round,
            "labelled_steps": self.labelled_steps,
            "best_round": self.best_round,
            "best_score": self.best_score,
            "history": [dict(h) for h in self.history],
        }

    def load_state_dict(self, state: dict) -> None:
        self.round = int(state["round"])
        self.labelled_steps = int(state["labelled_steps"])
        self.best_round = int(state["best_round"])
        self.best_score = float(state["best_score"])
        self.history = [dict(h) for h in state["history"]]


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
            "train_dagger: loss_type='auto' on continuous expert labels: fitting the deterministic action by MSE "
            "(the NLL of point labels drives the scale to 0 and the fit oscillates from round to round)."
        )
    else:
        logger.warning(
            "train_dagger: loss_type='nll' on DAgger's deterministic expert labels: the likelihood has no finite "
            "optimum (scale -> 0), so the fit oscillates and a round can end on a miss. Use loss_type='auto' or "
            "'mse'."
        )


def train_dagger(
    loss: BehaviorCloningLoss,
    optimizer: torch.optim.Optimizer,
    dataset: AggregatedDataset,
    mixture: MixturePolicy,
    relabel: ExpertRelabel,
    collect_env: EnvBase,
    schedule: BetaSchedule,
    *,
    num_rounds: int,
    frames_per_round: int,
    num_steps_initial: int,
    num_steps_per_round: int,
    batch_size: int,
    state: DAggerState,
    archive: PolicyArchive,
    validate: Callable[[TensorDictModuleBase], dict[str, float]],
    selection_key: str = "return",
    frames_per_batch: int | None = None,
    warm_start: bool = True,
    collect_seed: int = 0,
    generator: torch.Generator | None = None,
    agreement_fn: Callable[[torch.Tensor, torch.Tensor], float] | None = None,
    callback: Callable[[int, dict], None] | None = None,
    progress: bool = True,
    collector: str = "torchrl",
    num_workers: int = 1,
    env_fn: Callable[..., EnvBase] | None = None,
) -> DAggerState:
    """Run DAgger from ``state.round + 1`` to ``num_rounds`` (round 0 = BC on the dataset's initial demos).

    Args:
        loss: the BC loss on the learner, reading the label ``dataset.label_key``
            (``loss.set_keys(action="expert_action")``). With ``loss_type="auto"`` and bounded continuous
            actions it is switched to ``"mse"`` on the deterministic action (the labels are points, whose
            likelihood has no finite optimum; see ``_resolve_point_label_loss``).
        optimizer: optimiser of the loss' parameters.
        dataset: holds the initial demos as round 0 (``dataset.add(demos, round_index=0, label_from="action")``).
        mixture: ``MixturePolicy(expert, learner)`` with the learner trained by ``loss``.
        relabel: ``ExpertRelabel(expert)``, run as the collector's ``postproc``.
        collect_env: the env the mixture acts in (it must write the keys both policies read).
        schedule: β_i.

    Keyword Args:
        num_rounds: DAgger rounds N after the initial fit.
        frames_per_round: env steps collected (and labelled) per round.
        num_steps_initial: BC gradient steps of round 0.
        num_steps_per_round: BC gradient steps after each round's aggregation.
        batch_size: BC minibatch size.
        state: progress (restored in place on resume).
        archive: every round's policy (restored in place on resume).
        validate: ``validate(actor) -> metrics``; ``metrics[selection_key]`` (higher is better) picks the
            returned policy, e.g. :func:`validate_policy` bound to a validation env. Ties go to the later
            round (trained on more labels).
        selection_key: the validation metric maximised. Default ``"return"``.
        frames_per_batch: collector batch size (one expert call per batch). Default ``frames_per_round``.
        warm_start: continue training the previous round's weights (``True``) or re-initialise the learner and
            its optimiser each round (``False``, "train π̂_{i+1} on D" literally).
        collect_seed: round ``i`` seeds ``collect_env`` with ``collect_seed + i`` (resumable, reproducible).
        generator: minibatch sampling generator.
        agreement_fn: ``(learner_action, expert_action) -> rate``, for the agreement on collected states.
        callback: ``callback(round, metrics)`` after each round (the recipe logs and checkpoints there).
        progress: tqdm bars.
        collector: how each round's rollouts are collected (:data:`DAGGER_COLLECTORS`): ``"torchrl"`` (default),
            TorchRL's ``Collector`` on ``collect_env`` in this process; ``"multisync"``, TorchRL's
            ``MultiSyncCollector`` over ``num_workers`` processes, worker ``w`` stepping ``env_fn(seed=...)`` (seeded
            ``collect_seed + i + 10_000·w`` in round ``i``) with its own copy of the β-mixture (the learner as it is
            at the round's start, its coins seeded from ``(collect_seed + i, w)``); the expert labels are written
            here, on the gathered batch. The other adversarial choices do not fit: ``lean`` steps a
            :class:`~torchrl_irl.modules.TensorActor` policy, not a mixture with an expert; ``async`` would collect
            with the previous round's learner; ``ray`` is not wired for DAgger yet.
        num_workers: worker processes of ``collector="multisync"``.
        env_fn: ``env_fn(seed=...)`` builds one worker's env (picklable, e.g. ``functools.partial(make_env, id)``);
            needed by ``collector="multisync"``.

    The learner may live on another device than the envs (a GPU): it collects through a CPU copy of itself (its
    weights do not change during a round), and each BC fit moves the aggregated dataset to its device once.

    Metrics passed to ``callback`` (and kept in ``state.history``) per round: ``dagger/beta``,
    ``dagger/dataset_size``, ``dagger/labelled_steps``, ``dagger/expert_acted_fraction`` (share of the round's
    steps the expert executed), ``dagger/agreement_collected`` (π̂_i, the policy that collected, against the
    expert on the round's states), ``train/loss_bc``, ``dagger/best_round`` and ``validation/<k>`` for every
    metric of ``validate`` (for :func:`validate_policy`: return, normalised score, agreement on the new
    policy's own states, action MSE).

    Returns:
        ``state``, with ``state.best_round`` naming the policy to use (``archive.load_into(best_round, actor)``).
    """
    if num_rounds < 0:
        raise ValueError(f"num_rounds: expected >= 0, got {num_rounds}.")
    if frames_per_round < 1:
        raise ValueError(f"frames_per_round: expected >= 1, got {frames_per_round}.")
    frames_per_batch = frames_per_round if frames_per_batch is None else frames_per_batch
    if frames_per_batch < 1 or frames_per_round % frames_per_batch:
        raise ValueError(
            f"frames_per_batch: expected a divisor of frames_per_round={frames_per_round}, got {frames_per_batch}."
        )
    if collector not in DAGGER_COLLECTORS:
        raise ValueError(
            f"collector: DAgger's rollouts run through one of {DAGGER_COLLECTORS}, got {collector!r} (lean needs a "
            "TensorActor policy, not the β-mixture; async would collect with a stale learner)."
        )
    if collector == "multisync" and (env_fn is None or num_workers < 1):
        raise ValueError(f"collector='multisync' needs env_fn and num_workers >= 1, got {env_fn}, {num_workers}.")
    _check_shared(loss, mixture)
    _resolve_point_label_loss(loss, dataset)
    actor = loss.actor_network
    device = module_device(actor)
    scratch = copy.deepcopy(actor)
    if archive.initial is None:
        archive.initial = PolicyArchive._copy(actor)

    def fit(num_steps: int, round_index: int) -> dict:
        if not warm_start and round_index > 0:
            actor.load_state_dict(archive.initial)
            optimizer.state.clear()
        bc_metrics: dict = {}
        bs = batch_size
        if len(dataset) < batch_size:
            bs = len(dataset)
            logger.warning(
                "round %d: batch_size=%d exceeds the dataset (%d rows); using minibatches of %d.",
                round_index,
                batch_size,
                len(dataset),
                bs,
            )
        train_bc(
            loss,
            to_device(dataset.as_tensordict(), device),  # once per fit (a no-op on the CPU)
            None,
            optimizer,
            num_steps=num_steps,
            batch_size=bs,
            state=BCState(),
            best_actor=scratch,
            val_interval=num_steps,
            callback=lambda step, m: bc_metrics.update(m),
            generator=generator,
            progress=False,
        )
        return {"train/loss_bc": bc_metrics.get("train/loss_bc", float("nan"))}

    def finish(round_index: int, metrics: dict) -> None:
        archive.add(round_index, actor)
        val = validate(actor)
        if selection_key not in val:
            raise KeyError(f"selection_key {selection_key!r} not in the validation metrics {sorted(val)}.")
        score = float(val[selection_key])
        # Ties go to the later round: same validation score, trained on more (and more on-policy) labels.
        if score >= state.best_score:
            state.best_score, state.best_round = score, round_index
        metrics.update({f"validation/{k}": v for k, v in val.items()})
        metrics.update(
            {
                "dagger/round": round_index,
                "dagger/dataset_size": len(dataset),
                "dagger/labelled_steps": state.labelled_steps,
                "dagger/best_round": state.best_round,
            }
        )
        state.round = round_index
        state.history.append({k: float(v) for k, v in metrics.items()})
        if callback is not None:
            callback(round_index, metrics)

    pbar = tqdm(total=num_rounds + 1, initial=state.round + 1, desc="dagger rounds", disable=not progress)
    if state.round < 0:
        state.labelled_steps = len(dataset)
        metrics = fit(num_steps_initial, 0)
        metrics["dagger/beta"] = 1.0  # the initial demos are the expert's own
        finish(0, metrics)
        pbar.update(1)
    for i in range(state.round + 1, num_rounds + 1):
        beta = schedule(i)
        mixture.beta = beta
        if collector == "multisync":
            rollouts = _multisync_rollouts(
                mixture, relabel, env_fn, num_workers, frames_per_batch, frames_per_round, collect_seed + i
            )
        else:
            collect_env.set_seed(collect_seed + i)
            rollouts = Collector(
                collect_env,
                _on_cpu(mixture),
                frames_per_batch=frames_per_batch,
                total_frames=frames_per_round,
                postproc=relabel,
                exploration_type=ExplorationType.DETERMINISTIC,
                auto_register_policy_transforms=False,
            )
        batches = [batch.reshape(-1) for batch in rollouts]
        rollouts.shutdown()
        data = torch.cat(batches, 0)[:frames_per_round]
        metrics = {
            "dagger/beta": beta,
            "dagger/expert_acted_fraction": float(data[EXPERT_ACTED_KEY].float().mean()),
        }
        if agreement_fn is not None:
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                learner_action = actor(to_device(data.select(*actor.in_keys).copy(), device))["action"].cpu()
            metrics["dagger/agreement_collected"] = agreement_fn(learner_action, data[dataset.label_key])
        dataset.add(data, round_index=i)
        state.labelled_steps += data.shape[0]
        metrics.update(fit(num_steps_per_round, i))
        finish(i, metrics)
        pbar.set_postfix(beta=f"{beta:.2f}", best=state.best_round, refresh=False)
        pbar.update(1)
    pbar.close()
    return state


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
    """One round's rollouts over ``num_workers`` TorchRL worker processes (see :func:`train_dagger`)."""
    mixture = _on_cpu(mixture)
    return make_multisync_collector(
        [functools.partial(env_fn, seed=seed + 10_000 * w) for w in range(num_workers)],
        [functools.partial(_worker_mixture, mixture, episode_seed(seed, w)) for w in range(num_workers)],
        frames_per_batch=frames_per_batch,
        total_frames=frames_per_round,
        exploration_type=ExplorationType.DETERMINISTIC,
        postproc=relabel,
    )
