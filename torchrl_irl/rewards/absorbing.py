r"""The absorbing state after a termination, for adversarial imitation under variable horizons.

Under episodes that can *terminate* (Hopper falls), a learned per-step reward also prices the steps an episode
no longer has: GAIL's ``−log(1 − D) > 0`` pays for surviving whatever the expert did, and AIRL's
``f − log π(a|s)``, negative once the policy is sharp, pays for falling at once (the failure our Hopper
benchmark showed). Kostrikov et al. (2019, "Discriminator-Actor-Critic", arXiv:1809.02925) remove the bias by
completing every terminated episode with an *absorbing state* whose reward the discriminator learns like any
other. :class:`AbsorbingState` does this in closed form for on-policy batches.

Pad every episode to the horizon ``H``: an episode that terminates after ``L`` steps has ``L`` real steps and
``H − L`` absorbing ones. Let ``p`` be the fraction of absorbing steps in this padded occupancy (``p_E`` for
the demos, ``p_A`` for the agent) and ``l(x) = log q_E(x)/q_A(x)`` the logit the ordinary, class-balanced
discriminator learns on *real* transitions. The optimal discriminator of the padded occupancies
``ρ = (1 − p)·q + p·δ_absorbing`` is then exactly::

    real step       logit = l(x) + log(1 − p_E) − log(1 − p_A)      (real_logit_offset)
    absorbing step  logit = log p_E − log p_A                        (absorbing_logit)

so the two constants need no extra parameters and no extra samples: they are ratios of counts.
:class:`~torchrl_irl.rewards.transform.LearnedReward` (``absorbing=``) adds the offset to every real step's
logit, and to a terminating transition the reward of the absorbing steps it is followed by,
``r_abs·Σ_{k=1}^{H−L} γ^k`` (``r_abs`` = the reward form applied to ``absorbing_logit``, normalised like a
step). Time-limit truncations are not terminations: they get nothing. An agent that falls more often than the
expert (``p_A > p_E``) finds falling priced below the expert's rate and surviving above it; once it survives
like the expert both constants vanish.

``p_E`` is counted once on whole demo episodes (:meth:`AbsorbingState.observe_expert`), ``p_A`` on every agent
batch with exponential forgetting (:meth:`AbsorbingState.observe_agent`; the
:class:`~torchrl_irl.trainers.adversarial.AdversarialTrainer` calls it before the discriminator step). Counts
get half a pseudo-step (``p = (A + ½)/(N + A + 1)``), so a side that never terminates gives a finite logit.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import nn

from torchrl_irl.data.demos import STEP_KEY

__all__ = ["AbsorbingState", "discounted_sum"]


def discounted_sum(steps: torch.Tensor, discount: float) -> torch.Tensor:
    """``Σ_{k=1}^{m} γ^k`` for ``m = steps`` (``m`` when ``γ = 1``), float64: the discounted count of the absorbing
    steps after a termination (shared with :class:`~torchrl_irl.rewards.cost.CostReward`)."""
    m = steps.to(torch.float64)
    if discount == 1.0:
        return m
    return discount * (1.0 - discount**m) / (1.0 - discount)


class AbsorbingState(nn.Module):
    r"""Occupancy counts of the absorbing state and the two logit corrections they imply (module docstring).

    Args:
        horizon: ``H``, the episode length every episode is padded to (the env's time limit).

    Keyword Args:
        discount: ``γ`` of the policy optimiser, for the discounted absorbing tail of a terminating transition.
        agent_decay: per-batch forgetting of the agent's counts (``1/(1 − decay)`` batches in the window);
            0 uses the latest batch only.
        terminated_key: the termination flag (never ``done``: truncations are not terminations).
        step_count_key: episode steps taken so far, ``L`` on the last transition (TorchRL's ``StepCounter``).
        step_key: fallback for data without ``step_count_key``: the 0-based step index of
            :mod:`torchrl_irl.data.demos` (``L = step + 1``).

    Buffers (checkpointed with the module): ``expert_real``, ``expert_absorbing``, ``agent_real``,
    ``agent_absorbing`` (float64 counts) and ``observed`` (whether the agent side has been counted; before
    that both corrections are 0).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> state = AbsorbingState(horizon=10, discount=0.9)
        >>> def batch(terminated_at):  # one episode that terminates after `terminated_at` steps
        ...     n = terminated_at
        ...     return TensorDict({"next": {
        ...         "terminated": (torch.arange(1, n + 1) == n).unsqueeze(-1),
        ...         "step_count": torch.arange(1, n + 1).unsqueeze(-1)}}, [n])
        >>> state.absorbing_steps(batch(4)).tolist()
        [0.0, 0.0, 0.0, 6.0]
        >>> state.observe_expert(batch(8)); state.observe_agent(batch(2))
        >>> state.absorbing_logit < 0 < state.real_logit_offset  # the agent falls more often than the expert
        True
    """

    def __init__(
        self,
        horizon: int,
        *,
        discount: float = 0.99,
        agent_decay: float = 0.9,
        terminated_key: NestedKey = ("next", "terminated"),
        step_count_key: NestedKey = ("next", "step_count"),
        step_key: NestedKey = STEP_KEY,
    ) -> None:
        super().__init__()
        if not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"horizon: expected a positive episode length (the env's time limit), got {horizon!r}.")
        if not 0.0 <= discount <= 1.0:
            raise ValueError(f"discount: expected 0 <= discount <= 1, got {discount}.")
        if not 0.0 <= agent_decay < 1.0:
            raise ValueError(f"agent_decay: expected 0 <= decay < 1 (0: latest batch only), got {agent_decay}.")
        self.horizon = int(horizon)
        self.discount = float(discount)
        self.agent_decay = float(agent_decay)
        self.terminated_key = terminated_key
        self.step_count_key = step_count_key
        self.step_key = step_key
        for name in ("expert_real", "expert_absorbing", "agent_real", "agent_absorbing"):
            self.register_buffer(name, torch.zeros((), dtype=torch.float64))
        self.register_buffer("observed", torch.zeros((), dtype=torch.bool))

    # ------------------------------------------------------------------ counting
    def absorbing_steps(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``H − L`` on each terminating transition (0 elsewhere, and when ``L ≥ H``), float64 of the batch shape.

        Raises:
            KeyError: the termination flag or the step count is missing.
        """
        batch = tensordict.batch_size
        terminated = tensordict.get(self.terminated_key, None)
        if terminated is None:
            raise KeyError(
                f"AbsorbingState: the termination flag {self.terminated_key!r} is missing (keys: "
                f"{sorted(map(str, tensordict.keys(True, True)))}); the absorbing state follows terminations only."
            )
        terminated = terminated.reshape(batch).bool()
        length = tensordict.get(self.step_count_key, None)
        if length is None:
            step = tensordict.get(self.step_key, None)
            if step is None:
                raise KeyError(
                    f"AbsorbingState: needs the episode length at each termination, from {self.step_count_key!r} "
                    f"(TorchRL's StepCounter; make_env adds it) or the demos' 0-based {self.step_key!r}; found neither "
                    f"(keys: {sorted(map(str, tensordict.keys(True, True)))})."
                )
            length = step.reshape(batch).to(torch.float64) + 1
        length = length.reshape(batch).to(torch.float64)
        remaining = (self.horizon - length).clamp_min(0.0)
        return torch.where(terminated, remaining, torch.zeros_like(remaining))

    @staticmethod
    def _valid(tensordict: TensorDictBase) -> TensorDictBase:
        mask = tensordict.get(("collector", "mask"), None)
        flat = tensordict.reshape(-1)
        return flat[mask.reshape(-1).bool()] if mask is not None else flat

    @torch.no_grad()
    def observe_expert(self, demos: TensorDictBase) -> None:
        """Count the demos' real and absorbing steps (replaces earlier expert counts). Pass whole episodes."""
        demos = self._valid(demos)
        self.expert_real.fill_(float(demos.numel()))
        self.expert_absorbing.fill_(float(self.absorbing_steps(demos).sum()))

    @torch.no_grad()
    def observe_agent(self, batch: TensorDictBase) -> None:
        """Add one agent batch to the (exponentially forgotten) agent counts. Call once per batch."""
        batch = self._valid(batch)
        decay = self.agent_decay if bool(self.observed) else 0.0
        self.agent_real.mul_(decay).add_(float(batch.numel()))
        self.agent_absorbing.mul_(decay).add_(float(self.absorbing_steps(batch).sum()))
        self.observed.fill_(True)

    # ------------------------------------------------------------------ the corrections
    @staticmethod
    def _fraction(real: torch.Tensor, absorbing: torch.Tensor) -> float:
        return float((absorbing + 0.5) / (real + absorbing + 1.0))

    @property
    def expert_fraction(self) -> float:
        """``p_E``: fraction of the demos' padded steps that are absorbing (with half a pseudo-step)."""
        return self._fraction(self.expert_real, self.expert_absorbing)

    @property
    def agent_fraction(self) -> float:
        """``p_A``: the same for the agent's recent batches."""
        return self._fraction(self.agent_real, self.agent_absorbing)

    @property
    def absorbing_logit(self) -> float:
        """``log p_E − log p_A``: the optimal discriminator logit of an absorbing step (0 before observing)."""
        if not bool(self.observed):
            return 0.0
        return math.log(self.expert_fraction) - math.log(self.agent_fraction)

    @property
    def real_logit_offset(self) -> float:
        """``log(1 − p_E) − log(1 − p_A)``: added to every real step's logit (0 before observing)."""
        if not bool(self.observed):
            return 0.0
        return math.log1p(-self.expert_fraction) - math.log1p(-self.agent_fraction)

    def discounted_tail(self, steps: torch.Tensor) -> torch.Tensor:
        """``Σ_{k=1}^{m} γ^k`` for ``m = steps`` absorbing steps, with this state's discount (:func:`discounted_sum`)."""
        return discounted_sum(steps, self.discount)

    def metrics(self) -> dict[str, float]:
        """What to log: the two fractions and the two corrections."""
        return {
            "absorbing/expert_fraction": self.expert_fraction,
            "absorbing/agent_fraction": self.agent_fraction,
            "absorbing/absorbing_logit": self.absorbing_logit,
            "absorbing/real_logit_offset": self.real_logit_offset,
        }

    def extra_repr(self) -> str:
        return f"horizon={self.horizon}, discount={self.discount}, agent_decay={self.agent_decay}"
