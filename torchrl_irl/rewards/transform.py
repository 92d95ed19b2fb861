"""A TorchRL transform that writes a learned reward into ``("next", "reward")``.

The policy optimiser (PPO, TRPO, ...) never knows the reward was learned: it reads ``("next", "reward")`` as
usual. The env's own reward is moved to ``("next", "env_reward")``, for evaluation and logging only.
"""

from __future__ import annotations

import logging
import os
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from torchrl_irl.devices import module_device
from torchrl_irl.modules import check_stochastic_actor, policy_log_prob
from torchrl_irl.rewards.absorbing import AbsorbingState
from torchrl_irl.rewards.artefact import load_reward
from torchrl_irl.rewards.networks import LOGITS_KEY

logger = logging.getLogger(__name__)

__all__ = ["REWARD_FORMS", "LearnedReward", "learned_reward"]

RewardForm = Literal["gail", "log_d", "airl", "f", "g"]
REWARD_FORMS: tuple[str, ...] = ("gail", "log_d", "airl", "f", "g")
_DEFAULT_IN_KEY = {"gail": LOGITS_KEY, "log_d": LOGITS_KEY, "airl": "reward_f", "f": "reward_f", "g": "reward_g"}


def learned_reward(value: torch.Tensor, form: RewardForm, log_prob: torch.Tensor | None = None) -> torch.Tensor:
    r"""The policy's reward from a discriminator logit or a reward network's output.

    With ``l`` the logit of ``D = P(expert | s, a)`` (high = expert):

    * ``"gail"``: ``−log(1 − D) = −logsigmoid(−l) = softplus(l)`` (> 0). This *is* the GAIL paper's policy
      step (Ho & Ermon, 2016, arXiv:1606.03476): the paper's discriminator is high on the *policy*,
      ``D_paper = 1 − D``, and TRPO minimises the cost ``log D_paper = log(1 − D)``. Also imitation's default;
    * ``"log_d"``: ``log D = logsigmoid(l)`` (< 0), the GAN "non-saturating" generator form;
    * ``"airl"``: ``log D − log(1 − D) = f − log π(a|s)`` (Fu, Luo & Levine, 2018, arXiv:1710.11248), from
      ``value = f`` and ``log_prob``;
    * ``"f"`` / ``"g"``: ``value`` itself (AIRL's shaped ``f``, or the unshaped ``g`` for transfer/evaluation).

    All forms are finite for finite inputs (no ``log(x + eps)``) and non-decreasing in ``l``.

    Examples:
        >>> l = torch.tensor([-100.0, 0.0, 100.0])
        >>> learned_reward(l, "gail").round(decimals=4)
        tensor([  0.0000,   0.6931, 100.0000])
        >>> learned_reward(l, "log_d").round(decimals=4)
        tensor([-100.0000,   -0.6931,   -0.0000])
    """
    if form == "gail":
        return -F.logsigmoid(-value)
    if form == "log_d":
        return F.logsigmoid(value)
    if form == "airl":
        if log_prob is None:
            raise ValueError("learned_reward: form='airl' needs log_prob (log π(a|s)), got None.")
        return value - log_prob.reshape(value.shape).to(value.dtype)
    if form in ("f", "g"):
        return value
    raise ValueError(f"form: expected one of {REWARD_FORMS}, got {form!r}.")


def _sub(key: NestedKey, what: str) -> tuple[str, ...]:
    key = (key,) if isinstance(key, str) else tuple(key)
    if len(key) < 2 or key[0] != "next":
        raise ValueError(
            f"{what}: expected a key under 'next' (rewards of a transition live at ('next', ...)), got {key!r}."
        )
    return key[1:]


class LearnedReward(Transform):
    r"""Write a learned reward into ``("next", "reward")`` and keep the env's reward as ``("next", "env_reward")``.

    Why 12 parameters: a network's options are its constructor's keyword arguments, as TorchRL's modules take theirs.

    The reward comes from a reward/discriminator network run without gradient on the transition
    ``(s, a, s')`` and turned into a reward by :func:`learned_reward` (``form``):

    ==========  ========================================  ===========================================
    form        reward                                    network output read (``in_key``)
    ==========  ========================================  ===========================================
    ``gail``    ``−log(1 − D) = softplus(l)``              ``logits_expert_is_high``
    ``log_d``   ``log D = logsigmoid(l)``                 ``logits_expert_is_high``
    ``airl``    ``f − log π(a|s)``                        ``reward_f`` (+ ``log π``, see below)
    ``f``       ``f`` (AIRL's shaped reward)               ``reward_f``
    ``g``       ``g`` (AIRL's unshaped reward, transfer)   ``reward_g`` (pass ``AIRLRewardNet.g``)
    ==========  ========================================  ===========================================

    ``D = sigmoid(l)`` is the probability of *expert*. The GAIL paper's "TRPO step on the cost log D" uses the
    opposite convention (its D is high on the policy) and is ``form="gail"`` here, not ``"log_d"``. Under
    variable-length episodes the sign matters: ``"gail"`` (> 0) rewards surviving, ``"log_d"`` (< 0) rewards
    ending the episode early.

    For ``"airl"``, ``log π(a|s)`` is recomputed with ``actor`` when one is given (actions on a tanh bound
    clamped, as in the AIRL loss), else read from ``log_prob_key`` -- the log-probability the collecting policy
    wrote, which is the current policy's as long as the batch is relabelled before the policy update.

    Optional running normalisation (``normalize``): ``"standard"`` gives ``(r − μ)/σ``, ``"scale"`` gives
    ``r/σ`` (keeps the sign, hence the survival incentive of a positive reward); ``μ, σ`` are running
    statistics of the raw learned reward (Chan et al.'s parallel update), saved in ``state_dict`` and
    frozen with :meth:`freeze` (e.g. for evaluation). ``clip`` bounds the normalised reward.

    Variable horizons (``absorbing``, forms ``gail``, ``log_d``, ``airl``, and ``f`` on a GAIL logit): with an
    :class:`~torchrl_irl.rewards.absorbing.AbsorbingState` every real step's logit gets its
    ``real_logit_offset`` and a terminating transition also receives the reward of the absorbing steps that
    follow it up to the horizon, ``r_abs·Σ_{k=1}^{H−L} γ^k``, with ``r_abs`` the form applied to
    ``absorbing_logit`` and normalised (not counted in the statistics) and clipped like one step. That is the
    padded-occupancy discriminator of Kostrikov et al. (2019), in closed form (see
    :mod:`torchrl_irl.rewards.absorbing`). The absorbing state is a submodule: its counts are saved in this
    transform's ``state_dict``.

    A reward network that prices the absorbing tail itself (form ``"f"``; GCL's
    :class:`~torchrl_irl.rewards.cost.CostReward` with a ``horizon``) names, in ``absorbing_tail_key``, the key
    where it writes the discounted count ``Σ_{k=1}^{H−L} γ^k`` its reward includes, and gives the per-step reward
    of an absorbing step as ``absorbing_reward``. The transform takes that tail off, normalises the real step,
    and adds the absorbing steps back normalised (not counted in the statistics) and clipped like one step, as
    above: normalising the sum would shift the real steps by ``−μ`` and not the absorbing ones that follow them.

    Works in three places (the network's weights are shared, not copied, so discriminator updates are seen at
    once; keep the env in the training process):

    * as a collector ``postproc=`` and on any TED batch: ``batch = transform(batch)`` returns the relabelled
      batch (a shallow copy; the input is left as it was);
    * at replay-buffer sample time: ``ReplayBuffer(..., transform=LearnedReward(...))``;
    * inside a ``TransformedEnv``: in ``_step`` it reads the action (root) and the next observation (``next``);
      put it after the observation-normalisation transform that writes the keys it reads.

    It is idempotent: if ``("next", "env_reward")`` is already there (a batch relabelled twice, or collected in
    an env that already holds the transform), the env reward is kept and only ``("next", "reward")`` is
    rewritten.

    Args:
        reward_network: a discriminator (:func:`~torchrl_irl.rewards.networks.make_discriminator`), an
            :class:`~torchrl_irl.rewards.networks.AIRLRewardNet`, its ``.g``, or any TensorDict module writing
            ``in_key``. Held by reference and not registered as a submodule: this transform's ``state_dict``
            holds only the normalisation statistics.

    Keyword Args:
        form: ``"gail" | "log_d" | "airl" | "f" | "g"`` (table above). Default ``"gail"``.
        in_key: the network output read; default from ``form`` (table above).
        actor: for ``"airl"``: recompute ``log π(a|s)`` with this probabilistic actor.
        log_prob_key: for ``"airl"`` without ``actor``: where ``log π(a|s)`` is read. Default
            ``"action_log_prob"`` (what :func:`~torchrl_irl.networks.make_actor` writes).
        action_key: the action (for ``actor``). Default ``"action"``.
        action_bound_eps: relative tanh-bound clamp for ``actor``. Default 1e-6.
        reward_key: where the learned reward is written. Default ``("next", "reward")``.
        env_reward_key: where the env's reward is moved. Default ``("next", "env_reward")``.
        normalize: ``"none"`` (default), ``"standard"`` or ``"scale"``.
        clip: if set, the (normalised) reward is clamped to ``[−clip, clip]``.
        absorbing: an :class:`~torchrl_irl.rewards.absorbing.AbsorbingState` (variable horizons, above); its
            counts are updated by the trainer (``observe_agent`` once per batch), not here.

    Keys read: the network's ``in_keys`` (+ ``log_prob_key`` or the actor's ``in_keys`` and ``action_key``
    for ``"airl"``), ``reward_key``. Keys written: ``reward_key``, ``env_reward_key``.

    Examples:
        >>> import torch
        >>> from torchrl_irl.envs import make_env
        >>> from torchrl_irl.rewards.networks import make_discriminator
        >>> disc = make_discriminator(3, 1, hidden_sizes=(16,))
        >>> env = make_env("Pendulum-v1", seed=0).append_transform(LearnedReward(disc, form="gail"))
        >>> td = env.rollout(5)
        >>> bool((td["next", "reward"] > 0).all()), td["next", "env_reward"].shape
        (True, torch.Size([5, 1]))
        >>> batch = LearnedReward(disc, form="log_d")(td)  # relabel a collected batch
        >>> bool((batch["next", "reward"] < 0).all())
        True
    """

    #: one line saying what the reward is (set by :meth:`from_run`)
    description: str = ""
    #: the ``reward.json`` contents of an exported reward (set by :meth:`from_run`)
    artefact: dict | None = None

    def __init__(
        self,
        reward_network: TensorDictModuleBase,
        *,
        form: RewardForm = "gail",
        in_key: NestedKey | None = None,
        actor: TensorDictModuleBase | None = None,
        log_prob_key: NestedKey = "action_log_prob",
        action_key: NestedKey = "action",
        action_bound_eps: float = 1e-6,
        reward_key: NestedKey = ("next", "reward"),
        env_reward_key: NestedKey = ("next", "env_reward"),
        normalize: Literal["none", "standard", "scale"] = "none",
        clip: float | None = None,
        absorbing: AbsorbingState | None = None,
    ) -> None:
        if form not in REWARD_FORMS:
            raise ValueError(f"form: expected one of {REWARD_FORMS}, got {form!r}.")
        if normalize not in ("none", "standard", "scale"):
            raise ValueError(f"normalize: expected 'none', 'standard' or 'scale', got {normalize!r}.")
        if clip is not None and clip <= 0:
            raise ValueError(f"clip: expected a positive bound or None, got {clip}.")
        if not isinstance(reward_network, TensorDictModuleBase):
            raise TypeError(
                f"reward_network: expected a TensorDictModule, got {type(reward_network).__name__}. Use "
                "torchrl_irl.rewards.networks.make_discriminator or AIRLRewardNet."
            )
        if actor is not None:
            if form != "airl":
                raise ValueError(f"actor: only used by form='airl' (log π(a|s)), got form={form!r}; drop actor.")
            check_stochastic_actor(actor, who="LearnedReward(form='airl')")
        if absorbing is not None:
            if not isinstance(absorbing, AbsorbingState):
                raise TypeError(
                    f"absorbing: expected a torchrl_irl.rewards.absorbing.AbsorbingState or None, got "
                    f"{type(absorbing).__name__}."
                )
            # form 'f' on a GAIL/DAC discriminator is its logit itself (in_key logits_expert_is_high): corrected too
            logit_f = form == "f" and (in_key if in_key is not None else _DEFAULT_IN_KEY[form]) == LOGITS_KEY
            if form not in ("gail", "log_d", "airl") and not logit_f:
                raise ValueError(
                    f"absorbing: the absorbing state corrects a discriminator logit (forms 'gail', 'log_d', 'airl', "
                    f"or 'f' reading a discriminator's {LOGITS_KEY!r}); got form={form!r} reading "
                    f"{in_key if in_key is not None else _DEFAULT_IN_KEY[form]!r}, which is not a logit (AIRL's f "
                    "or g). Use form='airl' for AIRL's logit f - log pi, or absorbing=None."
                )
        if getattr(reward_network, "absorbing_tail_key", None) is not None:
            if form != "f":
                raise ValueError(
                    f"reward_network: {type(reward_network).__name__} prices the absorbing steps of a termination in "
                    f"its own reward (absorbing_tail_key), which form='f' reads as it is; got form={form!r}. Use "
                    "form='f'."
                )
            if absorbing is not None:
                raise ValueError(
                    f"absorbing: {type(reward_network).__name__} already prices the absorbing steps of a termination "
                    "(absorbing_tail_key); an AbsorbingState would add them twice. Pass absorbing=None."
                )
        self._reward_sub = _sub(reward_key, "reward_key")
        self._env_reward_sub = _sub(env_reward_key, "env_reward_key")
        net_in = [k if isinstance(k, str) else tuple(k) for k in reward_network.in_keys]
        super().__init__(in_keys=net_in, out_keys=[self._reward_sub, self._env_reward_sub])
        # Held by reference, outside the module tree: the trainer owns (optimises, checkpoints) the network.
        self.__dict__["_reward_network"] = reward_network
        self.__dict__["_actor"] = actor
        self.form = form
        self.in_key = in_key if in_key is not None else _DEFAULT_IN_KEY[form]
        self.log_prob_key = log_prob_key
        self.action_key = action_key
        self.action_bound_eps = float(action_bound_eps)
        self.reward_key = ("next", *self._reward_sub)
        self.env_reward_key = ("next", *self._env_reward_sub)
        self.normalize = normalize
        self.clip = clip
        self.absorbing = absorbing
        needed = list(net_in)
        if form == "airl":
            if actor is not None:
                needed += [k if isinstance(k, str) else tuple(k) for k in actor.in_keys] + [action_key]
            else:
                needed.append(log_prob_key)
        self._needed = list(dict.fromkeys(needed))
        # Running statistics of the raw learned reward (float64: counts reach millions).
        self.register_buffer("reward_mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("reward_var", torch.ones((), dtype=torch.float64))
        self.register_buffer("reward_count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("frozen", torch.zeros((), dtype=torch.bool))

    @classmethod
    def from_run(
        cls,
        path: str | os.PathLike,
        *,
        form: RewardForm | None = None,
        actor: TensorDictModuleBase | None = None,
        normalize: Literal["none", "standard", "scale"] | None = None,
    ) -> LearnedReward:
        """The learned reward a recipe exported (``<run dir>/reward/``), as a transform, in one call.

        Every IRL recipe (GAIL, AIRL, DAC, GCL, MaxEnt, density, preference) writes the artefact at each checkpoint
        and at the end (:mod:`torchrl_irl.rewards.artefact`). The loaded transform reads *raw* env keys (``observation``,
        ``action``, ...: listed in ``reward.json``'s ``input_keys``); the observation normalisation the network
        was trained with is applied inside it. With the trained form it gives exactly the trained values
        (frozen normalisation statistics); ``description`` (what was trained, the form it is read as, and how its
        values are normalised) and ``artefact`` (the ``reward.json`` contents) say what it is.

        The artefact is verified like a checkpoint before it is used (:func:`~torchrl_irl.rewards.artefact.load_reward`):
        integrity manifest, every key and size bound of ``reward.json`` before anything is allocated, tensor shapes,
        pickle-free ``reward.pt``, and the stored probe recomputed and compared.

        Which form to train a new policy on (AIRL, Fu et al. 2018, §5): ``"airl"`` (``f − log π``) re-creates the
        training reward, but ``log π`` must be the *new* policy's (pass ``actor=`` or collect with a policy that
        writes ``action_log_prob``); ``"g"`` (state-only AIRL: ``g(s)``) is the disentangled reward, the part that
        transfers to new dynamics; ``"f"`` keeps the shaping of the old policy's value and transfers poorly.
        AIRL recovers its reward under the *maximum-entropy* objective: train on ``g`` with MaxEnt RL,
        ``g − α log π(a|s)`` (``recipes/reward_transfer`` ``entropy_alpha=``); with plain RL a fresh policy can stall
        in a local optimum of ``g`` (README "Re-use and transfer of a learned reward").

        Args:
            path: a run directory (or its ``reward/`` directory).

        Keyword Args:
            form: the reward form; default the trained one. Another form (AIRL ``"airl"`` → ``"g"`` / ``"f"``,
                GAIL ``"gail"`` ↔ ``"log_d"`` ↔ ``"f"``, the logit itself, DAC's default) starts fresh running normalisation statistics (the trained ones
                describe another quantity).
            actor: for ``form="airl"``: recompute ``log π(a|s)`` with this policy.
            normalize: override the normalisation mode (default: the trained one).

        Raises:
            FileNotFoundError: no exported reward at ``path``.
            ValueError: a form the exported network cannot give, or one the artefact refuses (``refused_forms`` of
                ``reward.json``, e.g. a DAC-AIRL run's ``"airl"``: its SAC was trained on ``f``); an
                :class:`~torchrl_irl.integrity.IntegrityError` naming the file when a file is missing, altered,
                swapped in from another run, malformed or too large.

        Examples:
            >>> reward = LearnedReward.from_run("runs/airl_Pendulum-v1_seed0", form="g")  # doctest: +SKIP
            >>> env = make_env("Pendulum-v1").append_transform(reward)  # doctest: +SKIP
        """
        if form is not None and form not in REWARD_FORMS:
            raise ValueError(f"form: expected one of {REWARD_FORMS}, got {form!r}.")
        return load_reward(path, cls, form=form, actor=actor, normalize=normalize)

    @property
    def reward_network(self) -> TensorDictModuleBase:
        return self.__dict__["_reward_network"]

    @property
    def actor(self) -> TensorDictModuleBase | None:
        return self.__dict__["_actor"]

    # ------------------------------------------------------------------ normalisation
    def freeze(self) -> LearnedReward:
        """Stop updating the normalisation statistics (they are still applied)."""
        self.frozen.fill_(True)
        return self

    def unfreeze(self) -> LearnedReward:
        """Resume updating the normalisation statistics."""
        self.frozen.fill_(False)
        return self

    def _update_stats(self, r: torch.Tensor) -> None:
        x = r.detach().reshape(-1).to(torch.float64)
        n = x.numel()
        if n == 0:
            return
        mean, var = x.mean(), x.var(unbiased=False)
        count = self.reward_count
        tot = count + n
        delta = mean - self.reward_mean
        if count == 0:
            self.reward_mean.copy_(mean)
            self.reward_var.copy_(var)
        else:
            m2 = self.reward_var * count + var * n + delta.pow(2) * count * n / tot
            self.reward_mean.add_(delta * n / tot)
            self.reward_var.copy_(m2 / tot)
        self.reward_count.copy_(tot)

    def _normalise(self, r: torch.Tensor, *, update: bool = True) -> torch.Tensor:
        if self.normalize != "none":
            if update and not bool(self.frozen):
                self._update_stats(r)
            std = self.reward_var.sqrt().clamp_min(1e-8).to(r.dtype)
            if self.normalize == "standard":
                r = (r - self.reward_mean.to(r.dtype)) / std
            else:
                r = r / std
        if self.clip is not None:
            r = r.clamp(-self.clip, self.clip)
        return r

    # ------------------------------------------------------------------ core
    @torch.no_grad()
    def compute_reward(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The learned reward of each transition of a TED TensorDict (root + ``next``), ``[*batch, 1]``.

        Does not modify ``tensordict``; updates the normalisation statistics unless frozen.
        """
        missing = [k for k in self._needed if k not in tensordict.keys(True)]
        if missing:
            raise KeyError(
                f"LearnedReward(form={self.form!r}): {missing} missing from the transitions (keys: "
                f"{sorted(map(str, tensordict.keys(True, True)))}). It reads {self._needed}. Inside a "
                "TransformedEnv, append it after the transform writing these keys; for form='airl' without an "
                "actor the policy must write its log-probability (log_prob_key)."
            )
        inputs = tensordict.select(*self._needed).copy()
        out = self.reward_network(inputs)
        value = out.get(self.in_key, None)
        if value is None:
            raise KeyError(
                f"LearnedReward(form={self.form!r}): the network wrote {list(self.reward_network.out_keys)} but the "
                f"transform reads {self.in_key!r}. Pass in_key=... or build the network with that out_key."
            )
        log_prob = None
        if self.form == "airl":
            if self.actor is not None:
                log_prob, _ = policy_log_prob(
                    self.actor, inputs, action_key=self.action_key, action_bound_eps=self.action_bound_eps
                )
            else:
                log_prob = tensordict.get(self.log_prob_key)
        if self.absorbing is not None:  # every form it accepts is a function of the logit, AIRL's f − log π too
            value = value + self.absorbing.real_logit_offset
        priced_tail = self._priced_tail(out, value)
        if priced_tail is not None:  # the network's own absorbing tail: off before normalising, back after
            value = value - priced_tail[0] * priced_tail[1].reshape(value.shape).to(value.dtype)
        reward = learned_reward(value, self.form, log_prob)
        batch = tensordict.batch_size
        if reward.numel() != batch.numel():
            raise ValueError(
                f"LearnedReward: expected one reward per transition (batch {tuple(batch)}), got {tuple(reward.shape)}."
            )
        reward = self._normalise(reward.reshape(*batch, 1).to(torch.float32))
        if self.absorbing is not None:
            reward = reward + self._absorbing_tail(tensordict, reward)
        if priced_tail is not None:
            per_step = self._normalise(priced_tail[0].reshape(1).to(reward.dtype), update=False).reshape(())
            tail = priced_tail[1].reshape(reward.shape).to(torch.float64)
            reward = reward + (per_step.to(torch.float64) * tail).to(reward.dtype)
        return reward

    def _priced_tail(self, out: TensorDictBase, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``(absorbing_reward, discounted tail)`` of a network that prices the absorbing steps in its reward
        (``absorbing_tail_key``), ``None`` for any other."""
        key = getattr(self.reward_network, "absorbing_tail_key", None)
        if key is None:
            return None
        tail = out.get(key, None)
        if tail is None or tail.numel() != value.numel():
            raise KeyError(
                f"LearnedReward: {type(self.reward_network).__name__} names {key!r} as its absorbing tail but wrote "
                f"{'nothing there' if tail is None else f'shape {tuple(tail.shape)}'} (its reward: "
                f"{tuple(value.shape)}); it must write the discounted absorbing-step count of every transition."
            )
        return self.reward_network.absorbing_reward.detach().to(value.device, value.dtype), tail

    def _absorbing_tail(self, tensordict: TensorDictBase, reward: torch.Tensor) -> torch.Tensor:
        """The discounted reward of the absorbing steps after each terminating transition (0 elsewhere)."""
        steps = self.absorbing.absorbing_steps(tensordict).reshape(reward.shape)
        logit = torch.full((), self.absorbing.absorbing_logit, dtype=reward.dtype)
        per_step = learned_reward(logit, "f" if self.form == "airl" else self.form)
        per_step = self._normalise(per_step.reshape(1), update=False).reshape(())
        return (per_step.to(torch.float64) * self.absorbing.discounted_tail(steps)).to(reward.dtype)

    def _write(self, next_td: TensorDictBase, reward: torch.Tensor) -> None:
        env_reward = next_td.get(self._reward_sub, None)
        if env_reward is not None and self._env_reward_sub not in next_td.keys(True):
            next_td.set(self._env_reward_sub, env_reward)
            reward = reward.reshape(env_reward.shape).to(env_reward.dtype)
        next_td.set(self._reward_sub, reward)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Relabel a TED batch (collector output, replay-buffer sample, demos); return the relabelled batch.

        The result is a shallow copy (new structure, shared tensors): the input is not modified. That matters
        for collectors, which hand ``postproc`` their reused rollout buffer -- writing ``env_reward`` into it
        would leave a stale key behind for the next batch. A batch elsewhere than a GPU network (a replay sample
        stored on the CPU) is moved to the network's device first, and the result lives there.
        """
        if not isinstance(tensordict.get("next", None), TensorDictBase):
            raise KeyError(
                "LearnedReward: the batch has no 'next' sub-TensorDict; expected TED transitions with "
                "('next', 'observation'), ('next', 'reward'), ..."
            )
        device = module_device(self.reward_network)
        if device.type != "cpu" and tensordict.device != device:  # a replay sample kept on the CPU (DAC): moved once
            tensordict = tensordict.to(device)
        reward = self.compute_reward(tensordict)
        out = tensordict.copy()
        self._write(out.get("next"), reward)
        return out

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        # Reached only from env.reset: a reset has no transition, hence no reward to relabel.
        return next_tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        # The transition (s, a, s') spans both tensordicts: root keys (observation, action, log-prob) from
        # ``tensordict``, the next observation and the termination flag from ``next_tensordict``.
        transition = tensordict.exclude("next")
        transition.set("next", next_tensordict.copy())
        reward = self.compute_reward(transition)
        self._write(next_tensordict, reward)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # env_reward is an observation-like entry: present (zero) after a reset so rollouts match the specs.
        if self._env_reward_sub not in tensordict_reset.keys(True):
            spec = self.parent.output_spec["full_reward_spec"][self._reward_sub]
            tensordict_reset.set(self._env_reward_sub, spec.zero())
        return tensordict_reset

    def transform_output_spec(self, output_spec: Composite) -> Composite:
        output_spec = output_spec.clone()
        reward_spec = output_spec["full_reward_spec"][self._reward_sub]
        output_spec["full_observation_spec"][self._env_reward_sub] = reward_spec.clone()
        output_spec["full_reward_spec"][self._reward_sub] = Unbounded(
            shape=reward_spec.shape, dtype=torch.float32, device=reward_spec.device
        )
        return output_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(form={self.form!r}, in_key={self.in_key!r}, normalize={self.normalize!r}, "
            f"reward_key={self.reward_key}, env_reward_key={self.env_reward_key}, absorbing={self.absorbing})"
        )
