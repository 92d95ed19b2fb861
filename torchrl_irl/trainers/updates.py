"""The optimiser steps of the adversarial loop: discriminator, PPO and TRPO updates, and the non-finite guard.

Each update is a callable on a batch that returns its metrics and checkpoints its own counters
(``state_dict``/``load_state_dict``):

* :class:`DiscriminatorUpdate` -- ``num_updates`` optimiser steps of a GAIL/AIRL discriminator loss;
* :class:`PPOUpdate` -- epochs of minibatch SGD on TorchRL's :class:`~torchrl.objectives.ClipPPOLoss`, with a
  tensor-level fast path that computes exactly ClipPPOLoss's objective without per-minibatch TensorDicts;
* :class:`TRPOUpdate` -- :meth:`TRPOLoss.policy_step <torchrl_irl.objectives.trpo.TRPOLoss.policy_step>` and a
  separate value fit;
* :class:`NonFiniteGuard` -- skips a step on a non-finite loss and raises after a few in a row.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict

import torch
import torchrl
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.utils import distance_loss

from torchrl_irl.modules import TanhMLP, TensorActor, analytic_entropy
from torchrl_irl.objectives.trpo import TRPOLoss
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.trainers.backprop import (
    FlatGrads,
    FusedAdamStep,
    WrittenOutPPO,
    l2_value_grad,
    normalized_advantages,
)

logger = logging.getLogger(__name__)

__all__ = ["DiscriminatorUpdate", "NonFiniteGuard", "PPOUpdate", "TRPOUpdate"]


class NonFiniteGuard:
    """Skips optimiser steps on a non-finite loss, counts them, and raises after ``max_consecutive`` in a row.

    A skipped step leaves the parameters (and the optimiser state) unchanged.
    """

    def __init__(self, what: str, max_consecutive: int = 3) -> None:
        self.what = what
        self.max_consecutive = int(max_consecutive)
        self.consecutive = 0
        self.skipped = 0

    def ok(self, loss: torch.Tensor) -> bool:
        if bool(torch.isfinite(loss)):
            self.consecutive = 0
            return True
        self.consecutive += 1
        self.skipped += 1
        logger.warning(
            "%s: non-finite loss (%s); step skipped (%d in a row).", self.what, float(loss), self.consecutive
        )
        if self.consecutive >= self.max_consecutive:
            raise FloatingPointError(
                f"{self.what}: {self.consecutive} non-finite losses in a row; check the demos and the agent batch for "
                "NaN/inf inputs (validate_demos), or lower the learning rate."
            )
        return False

    def state_dict(self) -> dict[str, int]:
        return {"consecutive": self.consecutive, "skipped": self.skipped}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.consecutive, self.skipped = int(state["consecutive"]), int(state["skipped"])


def _mean(values: list[torch.Tensor | float]) -> float:
    return float(torch.stack([torch.as_tensor(v, dtype=torch.float32) for v in values]).mean()) if values else math.nan


class DiscriminatorUpdate:
    """The reward-model update of GAIL/AIRL: ``num_updates`` optimiser steps of a discriminator loss per batch.

    Called with each agent batch (``update(batch) -> metrics``), the trainer's generic reward-model step. The loss
    draws its uniform samples itself (its ``expert_batch_size`` / ``agent_batch_size`` and ``generator``): every
    step sees ``TensorDict(expert=<all demos>, agent=<the whole batch>)``. The expert's env reward is dropped when
    the update is built, so no step can read it.

    Args:
        loss: a :class:`~torchrl_irl.objectives.GAILDiscriminatorLoss` or
            :class:`~torchrl_irl.objectives.AIRLDiscriminatorLoss`.
        optimizer: over ``loss.parameters()``.

    Keyword Args:
        expert: the expert transitions, with the same observation keys as the agent's batches.
        num_updates: optimiser steps per batch.
        max_grad_norm: clip the gradient norm (``None``: no clipping).
        absorbing: the :class:`~torchrl_irl.rewards.absorbing.AbsorbingState` of a variable-horizon run (the one
            the :class:`~torchrl_irl.rewards.transform.LearnedReward` prices with): its agent occupancy counts
            are updated from every batch before the discriminator steps, and its metrics logged.
    """

    def __init__(
        self,
        loss: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        *,
        expert: TensorDictBase,
        num_updates: int,
        max_grad_norm: float | None = None,
        absorbing: AbsorbingState | None = None,
    ) -> None:
        if num_updates < 0:
            raise ValueError(f"num_discriminator_updates: expected >= 0, got {num_updates}.")
        if ("next", "reward") in expert.keys(True):
            # The expert's env reward is never an input of IRL training: remove it so no later step can read it.
            expert = expert.exclude(("next", "reward"))
        self.loss = loss
        self.optimizer = optimizer
        self.expert = expert
        self.num_updates = int(num_updates)
        self.max_grad_norm = max_grad_norm
        self.absorbing = absorbing
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("discriminator")

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        metrics: dict[str, float] = {}
        if self.absorbing is not None:  # the absorbing state's occupancy counts: once per batch
            self.absorbing.observe_agent(batch)
            metrics.update(self.absorbing.metrics())
        data = TensorDict(expert=self.expert, agent=batch)
        logs: dict[str, list] = defaultdict(list)
        for _ in range(self.num_updates):
            out = self.loss(data)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            if not self.guard.ok(total):
                continue
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
            self.optimizer.step()
            for k, v in out.items():
                logs[k].append(v.detach())
        metrics.update({f"discriminator/{k}": _mean(v) for k, v in logs.items()})
        metrics["discriminator/skipped_steps"] = float(self.guard.skipped)
        return metrics

    def state_dict(self) -> dict[str, int]:
        return self.guard.state_dict()

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.guard.load_state_dict(state)


_PPO_DIAGNOSTICS = ("loss_objective", "loss_critic", "kl_approx", "clip_fraction")
# TorchRL releases whose ClipPPOLoss.forward the fast path reproduces (checked by
# tests/trainers/test_adversarial.py::test_ppo_fast_path_equals_clip_ppo_loss). On any other release the fast path
# turns itself off (with the reason logged) instead of silently computing a different objective: run that test
# there and add the release here when it passes.
FAST_PATH_TORCHRL = ("0.15.",)
# ClipPPOLoss's private attributes the fast path reads; a release without them turns the fast path off.
_FAST_PATH_PRIVATE = ("_clip_bounds", "_has_critic")


class PPOUpdate:
    """Epochs of minibatch SGD on TorchRL's :class:`~torchrl.objectives.ClipPPOLoss`.

    Each epoch draws a permutation of the flattened batch (``generator``) and splits it into minibatches; each
    minibatch takes one step on ``loss_objective + loss_critic (+ loss_entropy)`` with the gradient norm clipped
    to ``max_grad_norm``.

    With ``fast=True`` (and a loss configuration it covers: ``entropy_bonus=False``, no value clipping, no delayed
    actor, no advantage normaliser, ``reduction="mean"``, a :class:`TensorActor`-shaped actor) each minibatch is
    computed on plain tensors -- the same formula as ``ClipPPOLoss.forward``, with the actor's own distribution
    class, unbiased-std advantage standardisation clamped at float32 resolution, ``log``-ratio clipping at
    ``loss._clip_bounds``, ``critic_coeff · distance_loss`` -- so that per-minibatch TensorDict work disappears.
    ``tests/trainers/test_adversarial.py`` checks that both paths give the same parameters. Otherwise, or with
    ``fast=False``, ``loss(minibatch)`` is called on TensorDict minibatches.

    With ``manual_backward=True`` (the default) and tanh MLPs for both networks (``make_actor(...,
    activation="tanh", state_dependent_scale=False)``, ``make_value``), an ``"l2"`` critic loss and no compilation,
    the fast path also skips autograd: the same objective's gradient is written out
    (:class:`~torchrl_irl.trainers.backprop.WrittenOutPPO`) into one flat gradient buffer that holds every
    parameter's ``.grad``, the norm is clipped on that buffer, and ``optimizer`` steps as usual (a fused
    ``torch.optim.Adam`` through its kernel, :class:`~torchrl_irl.trainers.backprop.FusedAdamStep`). It computes the
    same gradients as autograd up to float rounding (tested against ``ClipPPOLoss``, clipped and unclipped ratios, a
    clamped scale). ``manual_reason`` says why it is off when it is.

    Args:
        loss: the ClipPPOLoss (its actor and critic are the trained modules).
        optimizer: over ``loss.parameters()``.

    Keyword Args:
        num_epochs: passes over the batch.
        minibatch_size: transitions per step (the last minibatch of an epoch may be smaller).
        max_grad_norm: gradient-norm clip (``None``: none).
        generator: random source of the permutations (checkpoint it).
        fast: use the tensor-level path when the configuration allows it.
        compile: ``torch.compile`` the fast path's minibatch loss (pays a one-off compilation, tens of seconds on a
            laptop CPU; ``benchmarks/throughput.py --compile`` measures whether it pays back). Implies autograd.
        manual_backward: on the fast path, use the written-out gradients when the networks allow it.
    """

    def __init__(
        self,
        loss: ClipPPOLoss,
        optimizer: torch.optim.Optimizer,
        *,
        num_epochs: int,
        minibatch_size: int,
        max_grad_norm: float | None = 0.5,
        generator: torch.Generator | None = None,
        fast: bool = True,
        compile: bool = False,
        manual_backward: bool = True,
    ) -> None:
        if num_epochs < 1 or minibatch_size < 1:
            raise ValueError(f"ppo_epochs and minibatch_size must be >= 1, got {num_epochs}, {minibatch_size}.")
        self.loss = loss
        self.optimizer = optimizer
        self.num_epochs = int(num_epochs)
        self.minibatch_size = int(minibatch_size)
        self.max_grad_norm = max_grad_norm
        self.generator = generator
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("PPO")
        self.fast_reason = self._fast_unsupported() if fast else "fast=False"
        self.fast = self.fast_reason is None
        if fast and not self.fast:
            logger.info(
                "PPOUpdate: tensor fast path off (%s); using ClipPPOLoss on TensorDict minibatches.", self.fast_reason
            )
        if self.fast:
            self.actor = TensorActor(loss.actor_network)
            critic = loss.critic_network
            self.critic_net, self.critic_in_key = critic.module, critic.in_keys[0]
            self._minibatch_loss = self._minibatch_loss_eager
            if compile:
                # Inductor fuses the minibatch's small ops (forward and backward). The last minibatch of an epoch
                # may be smaller: dynamic=False compiles that shape once more.
                self._minibatch_loss = torch.compile(self._minibatch_loss_eager, dynamic=False)
        elif compile:
            logger.warning(
                "PPOUpdate: compile=True needs the tensor fast path (%s); running eagerly.", self.fast_reason
            )
        self.manual_reason = (
            "fast path off"
            if not self.fast
            else "manual_backward=False"
            if not manual_backward
            else "compile=True"
            if compile
            else f"loss_critic_type={loss.loss_critic_type!r} (written out for 'l2')"
            if loss.loss_critic_type != "l2"
            else WrittenOutPPO.unsupported(self.actor, self.critic_net, self.params)
        )
        self.manual = self.manual_reason is None
        if manual_backward and self.fast and not self.manual:
            logger.info("PPOUpdate: written-out gradients off (%s); the fast path uses autograd.", self.manual_reason)
        if self.manual:
            self._written = WrittenOutPPO(self.actor, self.critic_net, self.params)
            self._grads, self._manual_minibatch = self._written.grads, self._written.minibatch
            # a fused torch.optim.Adam (the recipes') is stepped through its kernel; any other optimiser by step()
            self._adam = None if FusedAdamStep.unsupported(optimizer) else FusedAdamStep(optimizer)

    def _fast_unsupported(self) -> str | None:
        loss = self.loss
        if type(loss) is not ClipPPOLoss:
            return f"{type(loss).__name__} is not ClipPPOLoss"
        if not torchrl.__version__.startswith(FAST_PATH_TORCHRL):
            return (
                f"torchrl {torchrl.__version__} is not among the releases the fast path was checked against "
                f"{FAST_PATH_TORCHRL} (run tests/trainers/test_adversarial.py, then add it to FAST_PATH_TORCHRL)"
            )
        missing = [name for name in _FAST_PATH_PRIVATE if not hasattr(loss, name)]
        if missing:
            return f"ClipPPOLoss of torchrl {torchrl.__version__} has no {missing} (its internals changed)"
        checks = {
            "entropy_bonus=True": loss.entropy_bonus,
            "clip_value set": loss.clip_value,
            "delay_actor=True": loss.delay_actor,
            "advantage_norm set": loss.advantage_norm is not None,
            "normalize_advantage_exclude_dims set": bool(loss.normalize_advantage_exclude_dims),
            "reduction != 'mean'": loss.reduction != "mean",
            "max_importance_ratio set": loss.max_importance_ratio is not None,
            "asymmetric clip": getattr(loss, "_asymmetric_clip", False),
            "no critic": not loss._has_critic,
        }
        for reason, bad in checks.items():
            if bad:
                return reason
        try:
            TensorActor(loss.actor_network)
        except TypeError as err:
            return str(err)
        critic = loss.critic_network
        if not isinstance(critic, TensorDictModule) or len(critic.in_keys) != 1:
            return "critic is not a one-input TensorDictModule"
        if list(critic.out_keys) != [loss.tensor_keys.value]:
            return "critic writes other keys than the loss's value key"
        return None

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        keys = self.loss.tensor_keys
        flat = batch.reshape(-1)
        n = flat.batch_size[0]
        logs: dict[str, list] = defaultdict(list)
        if self.fast:
            data = self._fast_data(flat)
            self._clip_bounds = self.loss._clip_bounds  # read once per batch (two log1p per read)
        else:
            needed = list(
                dict.fromkeys(
                    [
                        *self.loss.actor_network.in_keys,
                        *self.loss.critic_network.in_keys,
                        keys.action,
                        keys.sample_log_prob,
                        keys.advantage,
                        keys.value_target,
                    ]
                )
            )
            data = flat.select(*needed)
        if self.manual:
            with torch.no_grad():
                self._manual_epochs(data, n, logs)
        for _ in range(0 if self.manual else self.num_epochs):
            perm = torch.randperm(n, generator=self.generator)
            if self.fast:
                # One gather per epoch; the minibatches are then contiguous slices (the same rows as perm.split).
                shuffled = {k: v[perm] for k, v in data.items()}
            for start, idx in zip(range(0, n, self.minibatch_size), perm.split(self.minibatch_size), strict=True):
                if self.fast:
                    mb = {k: v[start : start + self.minibatch_size] for k, v in shuffled.items()}
                    total, diag = self._minibatch_loss(mb, *self._clip_bounds, self.loss.critic_coeff)
                else:
                    out = self.loss(data[idx])
                    total = sum(v for k, v in out.items() if k.startswith("loss_"))
                    diag = [out[k] for k in _PPO_DIAGNOSTICS]
                if not self.guard.ok(total):
                    continue
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                if self.max_grad_norm is not None:
                    logs["grad_norm"].append(self._clip_grad_norm())
                self.optimizer.step()
                logs["diag"].append(torch.stack([d.detach() for d in diag]) if not self.fast else diag)
        out = dict(
            zip((f"policy/{k}" for k in _PPO_DIAGNOSTICS), torch.stack(logs["diag"]).mean(0).tolist(), strict=True)
        )
        if logs["grad_norm"]:
            out["policy/grad_norm"] = float(torch.stack(logs["grad_norm"]).mean())
        out["policy/skipped_steps"] = float(self.guard.skipped)
        out["policy/kl"] = out.pop("policy/kl_approx")
        with torch.no_grad():
            dist = self.loss.actor_network.get_dist(flat.select(*self.loss.actor_network.in_keys))
            out["policy/entropy"] = float(analytic_entropy(dist).mean())
        return out

    def state_dict(self) -> dict[str, int]:
        return self.guard.state_dict()

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.guard.load_state_dict(state)

    def _clip_grad_norm(self) -> torch.Tensor:
        # torch.nn.utils.clip_grad_norm_ (foreach norm, coefficient max_norm / (norm + 1e-6) clamped at 1), without
        # its per-call grouping of tensors by device and dtype: the parameters are one CPU float32 group.
        grads = [p.grad for p in self.params if p.grad is not None]
        norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
        coef = (self.max_grad_norm / (norm + 1e-6)).clamp(max=1.0)
        torch._foreach_mul_(grads, coef)
        return norm

    def _fast_data(self, flat: TensorDictBase) -> dict[str, torch.Tensor]:
        keys = self.loss.tensor_keys
        advantage = flat.get(keys.advantage)
        data = {
            "actor_in": flat.get(self.actor.in_key),
            "critic_in": flat.get(self.critic_in_key),
            "log_prob": flat.get(keys.sample_log_prob).reshape(advantage.shape[:-1]),
            "advantage": advantage,
            "value_target": flat.get(keys.value_target),
        }
        prepared = self.actor.prepare_log_prob(flat.get(keys.action))
        data.update({f"lp_{k}": v for k, v in prepared.items()})
        return data

    def _minibatch_loss_eager(
        self, mb: dict[str, torch.Tensor], clip_low: torch.Tensor, clip_high: torch.Tensor, critic_coeff: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # ClipPPOLoss.forward (torchrl 0.15) for the configuration _fast_unsupported admits, on plain tensors.
        advantage = mb["advantage"]
        if self.loss.normalize_advantage and advantage.numel() > 1:
            eps = torch.finfo(torch.float).resolution
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(eps)
        prepared = {k[3:]: v for k, v in mb.items() if k.startswith("lp_")}
        log_prob = self.actor.log_prob(mb["actor_in"], prepared)
        log_weight = (log_prob - mb["log_prob"]).unsqueeze(-1)
        gain1 = log_weight.exp() * advantage
        log_weight_clip = log_weight.clamp(clip_low, clip_high)
        gain2 = log_weight_clip.exp() * advantage
        loss_objective = -torch.minimum(gain1, gain2).mean()
        value = self.critic_net(mb["critic_in"])
        loss_critic = (critic_coeff * distance_loss(mb["value_target"], value, self.loss.loss_critic_type)).mean()
        with torch.no_grad():  # _PPO_DIAGNOSTICS, in order, as one tensor
            diag = torch.stack(
                [
                    loss_objective,
                    loss_critic,
                    (-log_weight).mean(),
                    (log_weight_clip != log_weight).float().mean(),
                ]
            )
        return loss_objective + loss_critic, diag

    def _manual_epochs(self, data: dict[str, torch.Tensor], n: int, logs: dict[str, list]) -> None:
        """The epochs of the written-out path (under ``torch.no_grad``): the rows of the other paths (one
        permutation per epoch, consecutive minibatches), gathered and split once per epoch."""
        self._grads.install()  # a zero_grad(set_to_none=True) elsewhere may have dropped the views
        if self._adam is not None:
            self._adam.refresh()  # a resume may have replaced the optimiser's state tensors
        step = self.optimizer.step if self._adam is None else self._adam.step
        clip_low, clip_high = self._clip_bounds
        critic_coeff = float(self.loss.critic_coeff)  # a Python number: no tensor op per use
        data = WrittenOutPPO.prepare(data)
        for _ in range(self.num_epochs):
            perm = torch.randperm(n, generator=self.generator)
            shuffled = {k: v[perm] for k, v in data.items()}
            if self.loss.normalize_advantage:
                shuffled["advantage"] = normalized_advantages(shuffled["advantage"], self.minibatch_size)
            chunks = {k: v.split(self.minibatch_size) for k, v in shuffled.items()}
            for i in range(len(chunks["advantage"])):
                total, diag = self._manual_minibatch(
                    {k: v[i] for k, v in chunks.items()}, clip_low, clip_high, critic_coeff
                )
                if not self.guard.ok(total):
                    continue
                if self.max_grad_norm is not None:
                    logs["grad_norm"].append(self._grads.clip_norm_(self.max_grad_norm))
                step()
                logs["diag"].append(diag)


class TRPOUpdate:
    """One :meth:`TRPOLoss.policy_step` (natural-gradient step under a KL bound) and a separate value fit.

    Args:
        loss: the :class:`~torchrl_irl.objectives.trpo.TRPOLoss`.
        critic_optimizer: over the critic's parameters only.

    Keyword Args:
        critic_epochs: passes of minibatch regression on ``loss_critic`` after the policy step.
        critic_minibatch_size: transitions per value step.
        generator: random source of the permutations (checkpoint it).
        manual_backward: fit a tanh-MLP critic (``make_value``) with an ``"l2"``, ``"mean"`` loss by written-out
            gradients (:mod:`torchrl_irl.trainers.backprop`) on plain-tensor minibatches, the same rows and the same
            loss as ``loss.loss_critic`` on TensorDict minibatches (tested); ``manual_reason`` says why not.
    """

    def __init__(
        self,
        loss: TRPOLoss,
        critic_optimizer: torch.optim.Optimizer,
        *,
        critic_epochs: int,
        critic_minibatch_size: int,
        generator: torch.Generator | None = None,
        manual_backward: bool = True,
    ) -> None:
        self.loss = loss
        self.critic_optimizer = critic_optimizer
        self.critic_epochs = int(critic_epochs)
        self.critic_minibatch_size = int(critic_minibatch_size)
        self.generator = generator
        self.rejected_steps = 0
        self.manual_reason = self._manual_unsupported() if manual_backward else "manual_backward=False"
        self.manual = self.manual_reason is None
        if manual_backward and not self.manual:
            logger.info("TRPOUpdate: written-out value-fit gradients off (%s).", self.manual_reason)
        if self.manual:
            critic = loss.critic_network
            self._critic_mlp, self._critic_in_key = TanhMLP(critic.module), critic.in_keys[0]
            self._grads = FlatGrads(self._critic_mlp.parameters())
            self._grad_views = self._grads.views
            self._adam = None if FusedAdamStep.unsupported(critic_optimizer) else FusedAdamStep(critic_optimizer)

    def _manual_unsupported(self) -> str | None:
        loss, critic = self.loss, self.loss.critic_network
        if not isinstance(critic, TensorDictModule) or len(critic.in_keys) != 1:
            return "the critic is not a one-input TensorDictModule"
        if list(critic.out_keys) != [loss.tensor_keys.value]:
            return "the critic writes other keys than the loss's value key"
        reason = TanhMLP.unsupported(critic.module)
        if reason is not None:
            return f"critic: {reason}"
        if loss.loss_critic_type != "l2" or loss.reduction != "mean":
            return f"loss_critic_type={loss.loss_critic_type!r}, reduction={loss.reduction!r} (needs 'l2', 'mean')"
        owned = {id(p) for p in TanhMLP(critic.module).parameters()}
        trained = {id(p) for group in self.critic_optimizer.param_groups for p in group["params"]}
        if owned != trained:
            return "the critic optimiser's parameters are not exactly the critic MLP's"
        return None

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        info = self.loss.policy_step(batch)
        self.rejected_steps += int(not bool(info["step_accepted"]))
        keys = self.loss.tensor_keys
        flat = batch.reshape(-1)
        n = flat.batch_size[0]
        target = flat.get(keys.value_target)
        if self.manual and target.shape == (n, 1):
            critic_losses = self._manual_value_fit(flat.get(self._critic_in_key), target, n)
        else:
            critic_losses = self._value_fit(flat.select(*self.loss.critic_network.in_keys, keys.value_target), n)
        return {
            "policy/kl": float(info["kl"]),
            "policy/entropy": float(info["entropy"]),
            "policy/loss_critic": _mean(critic_losses),
            "policy/step_fraction": float(info["step_fraction"]),
            "policy/line_search_iterations": float(info["line_search_iterations"]),
            "policy/cg_residual": float(info["cg_residual"]),
            "policy/expected_improvement": float(info["expected_improvement"]),
            "policy/actual_improvement": float(info["actual_improvement"]),
            "policy/rejected_steps": float(self.rejected_steps),
        }

    def _value_fit(self, data: TensorDictBase, n: int) -> list[torch.Tensor]:
        critic_losses = []
        for _ in range(self.critic_epochs):
            for idx in torch.randperm(n, generator=self.generator).split(self.critic_minibatch_size):
                value_loss = self.loss.loss_critic(data[idx])
                self.critic_optimizer.zero_grad(set_to_none=True)
                value_loss.backward()
                self.critic_optimizer.step()
                critic_losses.append(value_loss.detach())
        return critic_losses

    @torch.no_grad()
    def _manual_value_fit(self, critic_in: torch.Tensor, target: torch.Tensor, n: int) -> list[torch.Tensor]:
        # The rows of _value_fit (one permutation per epoch, split into minibatches), gathered once per epoch.
        self._grads.install()
        if self._adam is not None:
            self._adam.refresh()
        step = self.critic_optimizer.step if self._adam is None else self._adam.step
        size = self.critic_minibatch_size
        critic_losses = []
        for _ in range(self.critic_epochs):
            perm = torch.randperm(n, generator=self.generator)
            xs, ts = critic_in[perm], target.detach()[perm]
            for start in range(0, n, size):
                value, inputs = self._critic_mlp.forward(xs[start : start + size])
                value_loss, d_value = l2_value_grad(value, ts[start : start + size])
                self._critic_mlp.backward(d_value, inputs, self._grad_views)
                step()
                critic_losses.append(value_loss)
        return critic_losses

    def state_dict(self) -> dict[str, int]:
        return {"rejected_steps": self.rejected_steps}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.rejected_steps = int(state["rejected_steps"])


# ----------------------------------------------------------------------------------------------------------------
# The loop
