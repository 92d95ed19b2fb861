"""The off-policy optimiser step of DAC: TorchRL's ``SACLoss`` on replay batches priced by the live discriminator.

:class:`SACUpdate` is one gradient step of soft actor-critic (Haarnoja et al. 2018, arXiv:1812.05905) as
TorchRL implements it (:class:`~torchrl.objectives.SACLoss`, two Q-networks, learned temperature, target
networks moved by :class:`~torchrl.objectives.SoftUpdate`), on a batch drawn from the agent replay of
:func:`~torchrl_irl.trainers.dac_data.make_agent_replay`. The replay's sample-time transform writes
``("next", "reward")`` from the discriminator *as it is when the batch is drawn*: the reward of a transition is
recomputed for every batch it appears in, never stored (Kostrikov et al. 2019, arXiv:1809.02925, §4).

Bootstrapping follows the TED flags: ``("next", "terminated")`` stops it, ``("next", "truncated")`` does not
(TorchRL's TD(0) target reads ``terminated``); a terminated transition with the absorbing state bootstraps into
``Q(s_a)`` (:mod:`torchrl_irl.trainers.dac_data`). Absorbing rows are left out of the actor and temperature
losses (the policy never acts in ``s_a``) and kept in the critic's.
"""

from __future__ import annotations

import logging

import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_irl.trainers.backprop_sac import WrittenOutSAC
from torchrl_irl.trainers.dac_data import ABSORBING_KEY
from torchrl_irl.trainers.updates import NonFiniteGuard

logger = logging.getLogger(__name__)

__all__ = ["SACUpdate"]


class SACUpdate:
    """One step of TorchRL's ``SACLoss`` per call, on a batch sampled from the agent replay.

    ``total = mean_real(loss_actor) + mean(loss_qvalue) + mean_real(loss_alpha)``, where ``mean_real`` averages
    over the rows that are not the absorbing state; one Adam step over the loss's parameters (the actor loss
    reads detached Q-parameters and the critic loss a no-grad target, so the three terms touch disjoint
    parameters), then a soft target update.

    Args:
        loss: ``SACLoss(..., reduction="none")`` (per-row losses, so absorbing rows can be masked).
        optimizer: over ``loss.parameters()``.
        target_update: the loss's ``SoftUpdate``.
        replay: the agent replay; its sample-time transform prices each batch.

    Keyword Args:
        max_grad_norm: clip the gradient norm (``None`` or 0: no clipping).
        absorbing_key: the root flag of absorbing rows.
        fast_path: step with :class:`~torchrl_irl.trainers.backprop_sac.WrittenOutSAC` (the same objective and
            update on plain tensors, tested against ``SACLoss``) where it covers the loss, optimiser and updater;
            elsewhere ``SACLoss``, with one log line saying why.

    Raises:
        ValueError: a loss with another reduction than ``"none"``.
    """

    def __init__(
        self,
        loss: SACLoss,
        optimizer: torch.optim.Optimizer,
        target_update: SoftUpdate,
        replay: ReplayBuffer,
        *,
        max_grad_norm: float | None = None,
        absorbing_key: str = ABSORBING_KEY,
        fast_path: bool = False,
    ) -> None:
        if loss.reduction != "none":
            raise ValueError(
                f"SACUpdate: expected SACLoss(reduction='none') (absorbing rows are masked out of the actor loss), "
                f"got reduction={loss.reduction!r}."
            )
        self.loss = loss
        self.optimizer = optimizer
        self.target_update = target_update
        self.replay = replay
        self.max_grad_norm = max_grad_norm or None
        self.absorbing_key = absorbing_key
        self.params = [p for p in loss.parameters() if p.requires_grad]
        self.guard = NonFiniteGuard("SAC")
        self.steps = 0
        self.fast: WrittenOutSAC | None = None
        if fast_path:
            reason = WrittenOutSAC.unsupported(loss, optimizer, target_update)
            if reason is None:
                self.fast = WrittenOutSAC(loss, optimizer, target_update)
            else:
                logger.info("SACUpdate: the written-out SAC step is off (%s); stepping SACLoss.", reason)

    def __call__(self) -> dict[str, torch.Tensor]:
        """Sample, price (the replay's transform), take one step; return detached diagnostics (tensors)."""
        batch = self.replay.sample()
        return self.step(batch)

    def step(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One SAC step on an already priced ``batch`` (``("next", "reward")`` set)."""
        real = ~batch.get(self.absorbing_key).reshape(-1)
        weight = real.to(torch.float32) / real.sum().clamp_min(1)
        if self.fast is not None:
            return self._fast_step(batch, real, weight)
        out = self.loss(batch)
        loss_actor = (out["loss_actor"].reshape(-1) * weight).sum()
        loss_alpha = (out["loss_alpha"].reshape(-1) * weight).sum()
        loss_qvalue = out["loss_qvalue"].mean()
        total = loss_actor + loss_qvalue + loss_alpha
        if self.guard.ok(total):
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            if self.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
            self.optimizer.step()
            self.target_update.step()
            self.steps += 1
        reward = batch.get(("next", "reward"))
        return {
            "sac/loss_actor": loss_actor.detach(),
            "sac/loss_qvalue": loss_qvalue.detach(),
            "sac/loss_alpha": loss_alpha.detach(),
            "sac/alpha": self.loss.log_alpha.detach().exp(),
            "sac/reward_mean": reward.mean(),
            "sac/absorbing_fraction": 1 - real.float().mean(),
        }

    @torch.no_grad()
    def _fast_step(self, batch: TensorDictBase, real: torch.Tensor, weight: torch.Tensor) -> dict[str, torch.Tensor]:
        total, diag = self.fast.compute(self.fast.batch_tensors(batch), actor_weight=weight)
        if self.guard.ok(total):
            self.fast.apply(self.max_grad_norm)
            self.steps += 1
        return {
            "sac/loss_actor": diag["loss_actor"],
            "sac/loss_qvalue": diag["loss_qvalue"],
            "sac/loss_alpha": diag["loss_alpha"],
            "sac/alpha": self.loss.log_alpha.detach().exp(),
            "sac/reward_mean": batch.get(("next", "reward")).mean(),
            "sac/absorbing_fraction": 1 - real.float().mean(),
        }

    def state_dict(self) -> dict[str, int]:
        return {"steps": self.steps, **self.guard.state_dict()}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.steps = int(state["steps"])
        self.guard.load_state_dict({k: state[k] for k in ("consecutive", "skipped")})
        if self.fast is not None:  # the optimiser may have been reloaded beside this
            self.fast.refresh()
