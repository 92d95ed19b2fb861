"""IQ-Learn's continuous update written out on plain tensors: forward, hand-derived backward, fused Adam, soft update.

One online IQ-Learn update (:class:`~torchrl_irl.trainers.iq_learn.IQLearnUpdate` on
:class:`~torchrl_irl.objectives.IQLearnLoss`) at the MuJoCo shapes (256×256 MLPs, 256 expert + 256 agent rows) runs
three actor passes (a sample for ``V(s)``, one for ``V(s')``, one for the actor loss) and four Q-network passes
(``Q(s, a)``, ``Q(s, ã)``, the target's ``Q(s', a')``, the actor loss's ``Q(s, ã)`` on detached parameters), each
through a TensorDict, ``to_module`` and a fresh ``TanhNormal``, then autograd, ``Adam`` (for-loop) and
``SoftUpdate``: 21 forward and 21 backward matmuls per update. ``benchmarks/iq_learn_speed.py`` profiles both paths
at those shapes on one thread (``benchmarks/results/iq_learn_speed.md``): the matmuls are about 60 % of
``IQLearnLoss``'s self CPU time, ``torch.tanh`` (the Q-network's activations) the next largest op, then the
TensorDict, distribution, autograd and for-loop Adam bookkeeping around them. :class:`WrittenOutIQLearn` computes
the same objective and its gradient by hand, in 19 matmuls:

* the actor runs once on ``[s; s']`` (the ``V(s)`` sample and the actor-loss sample read the same ``loc, scale``):
  two actor passes' work instead of three;
* the live Q-network runs once on ``[(s, a); (s, ã_V); ((s', a') without a target network); (s, ã_π)]``: the
  weight gradients come from the critic rows only (the actor loss reads detached Q-parameters), the action
  gradient of the ``ã_π`` rows from the same backward matmuls; the target network runs on ``(s', a')``;
* tanh layers as ``2·sigmoid(2z) − 1`` with the doubling done by the matmul
  (:mod:`torchrl_irl.trainers.backprop_sac`'s helpers, shared);
* the gradients land in one flat buffer (:class:`~torchrl_irl.trainers.backprop.FlatGrads`), the step is the
  optimiser's own ``Adam`` with ``fused=True`` (one kernel per parameter group: the critic and the actor keep their
  step sizes) and the soft update one ``torch._foreach_lerp_``.

The random draws are IQLearnLoss's, in its order (the ``V(s)`` sample, the ``V(s')`` sample, the actor-loss
sample), so with the same generator state both paths sample the same actions;
``tests/trainers/test_backprop_iq.py`` checks whole updates (parameters, Adam state, target parameters, the logged
metrics) against ``IQLearnLoss`` + ``Adam`` + ``SoftUpdate`` for every ``value_loss`` × ``regularizer``, with and
without a target network, online and offline. Not covered (:meth:`WrittenOutIQLearn.unsupported` names it and
:class:`~torchrl_irl.trainers.iq_learn.IQLearnUpdate` steps ``IQLearnLoss``): discrete actions, other network
shapes and optimisers.

Note:
    Per row ``r`` of ``N`` (``w_r = N/N_E`` on expert rows, 0 on agent rows), with ``reward = Q(s, a) − y``,
    ``y = γ(1 − terminated)V(s')`` and the χ² rows' weight ``c_r`` (``w_r``, 1 or 0):
    ``∂L/∂Q(s, a) = (−w_r + c_r·reward/(2·regularizer_alpha))/N``; ``∂L/∂Q(s, ã_V)`` is ``1/N``, ``w_r/N`` or
    ``w_r(1 − γ)/N`` (``value``, ``value_expert``, ``v0``); without a target network
    ``∂L/∂Q(s', a') = γ(1 − terminated)·(−∂L/∂Q(s, a) − {1, w_r, 0}/N)``. The actor loss
    ``E[α log π(ã|s) − Q(s, ã)]`` back-propagates through the reparameterised TanhNormal as in
    :mod:`torchrl_irl.trainers.backprop_sac`'s note (one critic, row weight ``1/N``). ``bc_coef > 0`` adds
    ``−bc_coef·E_expert[log π(a_E|s)]`` with ``x_E = atanh(a_E)`` fixed and ``z = (x_E − loc)/σ``:
    ``∂ log π/∂loc = z/σ`` and ``∂ log π/∂σ = (z² − 1)/σ``.
"""

from __future__ import annotations

import logging
import math

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torch import nn

from torchrl_irl.objectives.iq_learn import IQLearnLoss
from torchrl_irl.trainers.backprop import FlatGrads
from torchrl_irl.trainers.backprop_sac import (
    SAC_CHECKED_VERSIONS,
    activate,
    activation_backward_,
    mlp_layers,
    tanh_from_doubled_,
    tanh_normal_actor_layers,
    weight_grad,
)

logger = logging.getLogger(__name__)

__all__ = ["IQ_CHECKED_VERSIONS", "WrittenOutIQLearn"]

# releases this reproduces IQLearnLoss on (tests/trainers/test_backprop_iq.py); elsewhere unsupported() says so
IQ_CHECKED_VERSIONS = SAC_CHECKED_VERSIONS

_ACTOR_PREFIX = "actor_network_params.module.0.module.0."
_Q_PREFIX = "qvalue_network_params.module."


class WrittenOutIQLearn:
    """One continuous ``IQLearnLoss`` + ``Adam`` + ``SoftUpdate`` step on plain tensors.

    The actor is :func:`~torchrl_irl.networks.make_actor`'s continuous one (an MLP → ``NormalParamExtractor`` with a
    biased-softplus scale → ``TanhNormal`` bounded by the action spec), the Q-network
    :func:`~torchrl_irl.networks.make_qvalue`'s MLP on ``cat(observation, action)``, as
    :func:`~torchrl_irl.trainers.iq_learn.iq_learn_networks` builds them. The parameters, optimiser state and target
    parameters are the loss's, optimiser's and updater's own: a checkpoint is the same whichever path stepped it.

    Args:
        loss: the continuous ``IQLearnLoss`` (``reduction="mean"``).
        optimizer: ``torch.optim.Adam`` over the loss's parameters (one group per network, or one for both);
            switched to ``fused=True`` (how Adam computes its step, not what it computes).
        target_update: the loss's ``SoftUpdate`` (``None`` without a target network).

    Raises:
        TypeError: for anything else (:meth:`unsupported` says why; the callers then step ``IQLearnLoss``).
    """

    def __init__(self, loss: nn.Module, optimizer: torch.optim.Optimizer, target_update: object | None) -> None:
        reason = self.unsupported(loss, optimizer, target_update)
        if reason is not None:
            raise TypeError(f"WrittenOutIQLearn: {reason}.")
        self.loss, self.optimizer, self.target_update = loss, optimizer, target_update
        named = dict(loss.named_parameters())
        buffers = dict(loss.named_buffers())
        actor_net = loss.actor_network.module[0].module
        self.actor_idx, self.actor_act = mlp_layers(actor_net[0])
        self.actor_params = [named[f"{_ACTOR_PREFIX}{i}.{n}"] for i in self.actor_idx for n in ("weight", "bias")]
        extractor = actor_net[1]
        self.scale_bias = float(extractor.scale_mapping.bias)
        self.scale_min = float(extractor.scale_mapping.min_val)
        self.q_idx, self.q_act = mlp_layers(loss.qvalue_network.module)
        self.q_params = [named[f"{_Q_PREFIX}{i}.{n}"] for i in self.q_idx for n in ("weight", "bias")]
        self.use_target = loss.use_target_network
        self.q_targets = (
            [buffers[f"target_{_Q_PREFIX}{i}.{n}"] for i in self.q_idx for n in ("weight", "bias")]
            if self.use_target
            else []
        )
        self.params = [p for group in optimizer.param_groups for p in group["params"]]
        self.grads = FlatGrads(self.params)
        self.grad_actor = self.grads.of(self.actor_params)
        self.grad_q = self.grads.of(self.q_params)
        keys = loss.tensor_keys
        self.obs_key = loss.actor_network.in_keys[0]
        self.action_key, self.terminated_key = keys.action, keys.terminated
        nxt = keys.next
        self.next_obs_key = (*((nxt,) if isinstance(nxt, str) else nxt), self.obs_key)
        dist_kwargs = loss.actor_network.module[1].distribution_kwargs
        low, high = dist_kwargs["low"], dist_kwargs["high"]
        self.affine = bool((high != 1.0).any() or (low != -1.0).any())
        first = self.q_params[0]
        device, dtype = first.device, first.dtype
        self.act_loc = ((high + low) / 2).to(device, dtype)
        self.act_scale = ((high - low) / 2).to(device, dtype)
        self.log_act_scale_sum = self.act_scale.abs().log().sum() if self.affine else None
        self.gamma, self.alpha = loss.gamma, loss.alpha
        self.bc_coef, self.action_bound_eps = loss.bc_coef, loss.action_bound_eps
        self.act_low, self.act_high = low.to(device, dtype), high.to(device, dtype)
        self.tau = 1 - target_update.eps if self.use_target else None  # SoftUpdate: target.lerp_(source, 1 - eps)
        self.lim = 1.0 - torch.finfo(dtype).resolution
        self.log_sqrt_2pi = math.log(math.sqrt(2 * math.pi))
        self.refresh()
        self._buffers: dict[tuple[str, int], torch.Tensor] = {}  # work buffers reused from step to step

    @staticmethod
    def unsupported(loss: nn.Module, optimizer: torch.optim.Optimizer, target_update: object | None) -> str | None:
        """Why this ``IQLearnLoss``/optimiser/updater is not covered (``None`` if it is)."""
        import torchrl
        from torchrl.objectives import SoftUpdate

        for name, mod in (("torch", torch), ("torchrl", torchrl)):
            if not mod.__version__.startswith(IQ_CHECKED_VERSIONS[name]):
                return (
                    f"{name} {mod.__version__} is not among the checked releases {IQ_CHECKED_VERSIONS[name]} "
                    "(run tests/trainers/test_backprop_iq.py and extend IQ_CHECKED_VERSIONS)"
                )
        if type(loss) is not IQLearnLoss:
            return f"{type(loss).__name__} is not IQLearnLoss"
        if loss.discrete:
            return "discrete actions (the soft-Q policy has no actor; IQLearnLoss steps it)"
        if loss.reduction != "mean":
            return f"reduction={loss.reduction!r} (supported: 'mean')"
        keys = loss.tensor_keys
        if keys.terminated != (keys.next, "terminated") and keys.terminated != ("next", "terminated"):
            return f"terminated key {keys.terminated!r} outside the next group"
        actor = loss.actor_network
        layers = tanh_normal_actor_layers(actor)
        if isinstance(layers, str):
            return layers
        q_net = loss.qvalue_network
        obs_key = actor.module[0].in_keys[0]
        if list(q_net.in_keys) != [obs_key, keys.action] or list(q_net.out_keys) != [keys.state_action_value]:
            return (
                f"the Q-network reads {list(q_net.in_keys)} (expected [{obs_key!r}, {keys.action!r}], the actor's "
                "observation and the action) or does not write state_action_value"
            )
        if type(q_net.module).__name__ != "MLP":
            return f"the Q-network module {type(q_net.module).__name__} is not an MLP"
        q_layers = mlp_layers(q_net.module)
        if isinstance(q_layers, str):
            return f"Q-network: {q_layers}"
        if q_net.module[q_layers[0][-1]].out_features != 1:
            return "the Q-network has more than one output"
        named = dict(loss.named_parameters())
        expected = [f"{_Q_PREFIX}{i}.{n}" for i in q_layers[0] for n in ("weight", "bias")]
        expected += [f"{_ACTOR_PREFIX}{i}.{n}" for i in layers[0] for n in ("weight", "bias")]
        if list(named) != expected:
            return f"the loss's parameters are {list(named)}, expected {expected}"
        if len({(p.dtype, p.device) for p in named.values()}) != 1:
            return "parameters of several dtypes or devices"
        if type(optimizer) is not torch.optim.Adam:
            return f"the optimiser is {type(optimizer).__name__}, not torch.optim.Adam"
        in_groups = [id(p) for group in optimizer.param_groups for p in group["params"]]
        if sorted(in_groups) != sorted(id(p) for p in named.values()):
            return "the optimiser's parameters are not exactly the loss's"
        for group in optimizer.param_groups:
            if group.get("amsgrad") or group.get("maximize") or group.get("capturable") or group.get("differentiable"):
                return "Adam with amsgrad/maximize/capturable/differentiable"
        if optimizer._optimizer_step_pre_hooks or optimizer._optimizer_step_post_hooks:
            return "optimiser step hooks are registered"
        if loss.use_target_network:
            if type(target_update) is not SoftUpdate or target_update.loss_module is not loss:
                return "the target update is not the loss's SoftUpdate"
            sources = sorted(map(str, target_update._sources.keys(True, True)))
            want = sorted(
                str(("qvalue_network_params", "module", str(i), n)) for i in q_layers[0] for n in ("weight", "bias")
            )
            if sources != want:
                return f"the SoftUpdate moves {sources}, expected the Q-network's {want}"
        elif target_update is not None:
            return "a target update without a target network"
        return None

    # ------------------------------------------------------------------------------------------------------------

    def batch_tensors(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """The tensors one step reads from ``TensorDict(expert=..., agent=...)`` (agent optional), the expert rows
        first; the groups are checked as ``IQLearnLoss`` checks them (a missing key: its ``KeyError``)."""
        loss, keys = self.loss, self.loss.tensor_keys
        groups = [loss._group(batch, keys.expert, required=True)]
        agent = loss._group(batch, keys.agent, required=False)
        if agent is not None:
            groups.append(agent)

        def cat(key: object) -> torch.Tensor:
            parts = [g.get(key) for g in groups]
            return parts[0] if len(parts) == 1 else torch.cat(parts, 0)

        return {
            "obs": cat(self.obs_key),
            "action": cat(self.action_key),
            "next_obs": cat(self.next_obs_key),
            "terminated": cat(self.terminated_key).reshape(-1),
            "n_expert": groups[0].shape[0],
            "online": agent is not None,
        }

    def _buf(self, name: str, index: int, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
        buf = self._buffers.get((name, index))
        if buf is None or buf.shape != shape:
            buf = self._buffers[(name, index)] = like.new_empty(shape)
        return buf

    def _q_forward(
        self, x: torch.Tensor, params: list[torch.Tensor], name: str
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The Q-network on ``x`` (``[R, obs + act]``): ``([R], the layers' inputs)``."""
        h, inputs = x, []
        last = len(params) // 2 - 1
        for i in range(last + 1):
            inputs.append(h)
            w, b = params[2 * i], params[2 * i + 1]
            if i == last:  # one output unit as (W hᵀ)ᵀ: a matmul with one output column is slow
                return torch.addmm(b.unsqueeze(1), w, h.t()).reshape(-1), inputs
            out = self._buf(name, i, (x.shape[0], w.shape[0]), x)
            if self.q_act == "tanh":  # 2z straight from the matmul (exact: a power of two)
                h = tanh_from_doubled_(torch.addmm(b, h, w.t(), beta=2.0, alpha=2.0, out=out))
            else:
                h = activate(torch.addmm(b, h, w.t(), out=out), self.q_act)
        raise AssertionError("unreachable")

    def compute(self, data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """IQLearnLoss's objective (critic terms + actor loss) and its gradient, written into the ``.grad`` buffer.

        Why it is long: one algorithm written as one sequence of steps; split, its order would be harder to check
        against the loss. Call under ``torch.no_grad()``. Returns ``(total, diagnostics)`` with IQLearnLoss's keys
        (reduced) and ``loss_critic``.
        """
        obs, next_obs, action = data["obs"], data["next_obs"], data["action"]
        n, ne = obs.shape[0], data["n_expert"]
        alpha, gamma, loss = self.alpha, self.gamma, self.loss
        # -- the actor on [s; s'], three reparameterised draws in IQLearnLoss's order ---------------------------
        h = torch.cat([obs, next_obs], 0)
        actor_inputs = []
        p = self.actor_params
        last = len(p) // 2 - 1
        for i in range(last + 1):
            actor_inputs.append(h)
            if i < last:
                out = self._buf("actor", i, (h.shape[0], p[2 * i].shape[0]), h)
                h = activate(torch.addmm(p[2 * i + 1], h, p[2 * i].t(), out=out), self.actor_act)
            else:  # the head (2·action units) as (W hᵀ)ᵀ: a matmul with 12 output columns is twice as slow
                h = torch.addmm(p[2 * i + 1].unsqueeze(1), p[2 * i], h.t()).t()
        loc2, raw2 = h.chunk(2, -1)
        pre = raw2 + self.scale_bias
        sig2 = torch.sigmoid(pre)
        scale2 = F.softplus(pre) + self.scale_min  # ≥ scale_lb: the extractor's clamp is a no-op
        loc = torch.cat([loc2, loc2[:n]], 0)  # rows: V(s) draw, V(s') draw, actor-loss draw
        scale = torch.cat([scale2, scale2[:n]], 0)
        eps = loc.new_empty(loc.shape)
        for k in range(3):
            eps[k * n : (k + 1) * n].normal_()
        x = loc + eps * scale
        t = x.tanh().clamp_(-self.lim, self.lim)
        sampled = self.act_loc + self.act_scale * t if self.affine else t
        normal = -((x - loc) ** 2) / (2 * scale**2) - scale.log() - self.log_sqrt_2pi
        ladj = 2.0 * (math.log(2.0) - x - F.softplus(-2.0 * x))
        log_prob = normal.sum(-1) - ladj.sum(-1)
        if self.affine:
            log_prob = log_prob - self.log_act_scale_sum
        lp_v, lp_next, lp_pi = log_prob[:n], log_prob[n : 2 * n], log_prob[2 * n :]
        a_v, a_next, a_pi = sampled[:n], sampled[n : 2 * n], sampled[2 * n :]
        # -- Q: live on [(s, a); (s, ã_V); ((s', a')); (s, ã_π)], the target on (s', a') ---------------------------
        blocks = [torch.cat([obs, action], -1), torch.cat([obs, a_v], -1)]
        x_next = torch.cat([next_obs, a_next], -1)
        if not self.use_target:
            blocks.append(x_next)
        blocks.append(torch.cat([obs, a_pi], -1))
        q_all, q_inputs = self._q_forward(torch.cat(blocks, 0), self.q_params, "q")
        q, q_v, q_pi = q_all[:n], q_all[n : 2 * n], q_all[-n:]
        q_next = self._q_forward(x_next, self.q_targets, "target")[0] if self.use_target else q_all[2 * n : 3 * n]
        v = q_v - alpha * lp_v
        gamma_nt = gamma * (~data["terminated"].bool()).to(q.dtype)
        y = gamma_nt * (q_next - alpha * lp_next)
        reward = q - y
        we = torch.zeros_like(q)
        we[:ne] = n / ne
        ra4 = 4.0 * loss.regularizer_alpha
        value_rows = {"value": 1.0, "value_expert": we, "v0": we * (1.0 - gamma)}[loss.value_loss]
        value_term = value_rows * v if loss.value_loss == "v0" else value_rows * (v - y)
        chi_rows = {"expert": we, "all": 1.0, "none": 0.0}[loss.regularizer]
        loss_softq = -(we * reward).mean()
        loss_value = value_term.mean()
        loss_chi2 = (chi_rows * reward.square()).mean() / ra4 if loss.regularizer != "none" else q.new_zeros(())
        loss_actor = (alpha * lp_pi - q_pi).mean()
        loss_critic = loss_softq + loss_value + loss_chi2
        # -- Q backward: the weight gradients from the critic rows, ∂/∂ã_π from the same matmuls ----------------
        d_reward = (chi_rows * reward * (2.0 / ra4) - we) / n
        d_q = [d_reward, (value_rows * torch.ones_like(q)) / n]
        if not self.use_target:
            y_rows = 0.0 if loss.value_loss == "v0" else value_rows
            d_q.append(gamma_nt * (-d_reward - y_rows / n))
        rows_w = len(d_q) * n
        d_q.append(q.new_full((n,), -1.0 / n))  # the actor loss's −Q(s, ã_π): input gradient only
        dz = torch.cat(d_q, 0).unsqueeze(-1)
        gq, qp = self.grad_q, self.q_params
        act_dim = a_pi.shape[-1]
        for i in range(len(qp) // 2 - 1, -1, -1):
            h_in = q_inputs[i]
            weight_grad(dz[:rows_w], h_in[:rows_w], gq[2 * i])
            torch.sum(dz[:rows_w], 0, out=gq[2 * i + 1])
            if i > 0:
                w = qp[2 * i]
                dh = self._buf("q_grad", i, h_in.shape, h_in)
                torch.mul(dz, w, out=dh) if w.shape[0] == 1 else torch.mm(dz, w, out=dh)
                dz = activation_backward_(dh, h_in, self.q_act)
        # (W_aᵀ dzᵀ)ᵀ: a matmul with 6 output columns is three times slower than its transpose
        d_action = torch.mm(qp[0][:, -act_dim:].t(), dz[-n:].t()).t()
        # -- actor backward (the actor-loss rows) --------------------------------------------------------------
        wa = alpha / n
        t_pi = t[2 * n :]
        d_t = d_action * self.act_scale if self.affine else d_action
        d_loc = d_t * (1 - t_pi.square()) + wa * (2.0 * t_pi)
        d_scale = eps[2 * n :] * d_loc - wa / scale2[:n]
        bc_diag = {}
        if self.bc_coef > 0.0:  # −bc_coef·E_expert[log π(a_E|s)], a_E clamped off the tanh bounds (clamp_to_bounds)
            margin = self.action_bound_eps * (self.act_high - self.act_low)
            lo, hi = self.act_low + margin, self.act_high - margin
            a_e = action[:ne]
            clamped = ((a_e < lo) | (a_e > hi)).any(-1)
            a_e = torch.maximum(torch.minimum(a_e, hi), lo)
            t_e = (a_e - self.act_loc) / self.act_scale if self.affine else a_e
            x_e = t_e.clamp(-self.lim, self.lim).atanh()  # SafeTanhTransform's inverse
            loc_e, scale_e = loc2[:ne], scale2[:ne]
            z = (x_e - loc_e) / scale_e
            lp_e = (-0.5 * z.square() - scale_e.log() - self.log_sqrt_2pi).sum(-1)
            lp_e = lp_e - (2.0 * (math.log(2.0) - x_e - F.softplus(-2.0 * x_e))).sum(-1)
            if self.affine:
                lp_e = lp_e - self.log_act_scale_sum
            c = self.bc_coef / ne  # ∂/∂log π(a_E|s) of each expert row is −c
            d_loc[:ne] -= c * z / scale_e
            d_scale[:ne] -= c * (z.square() - 1.0) / scale_e
            bc_diag = {
                "loss_bc": -self.bc_coef * lp_e.mean(),
                "expert_log_prob": lp_e.mean(),
                "clamped_fraction": clamped.to(q.dtype).mean(),
            }
        d_out = torch.cat([d_loc, d_scale * sig2[:n]], -1)
        ga = self.grad_actor
        dz = d_out
        for i in range(last, -1, -1):
            h_in = actor_inputs[i][:n]
            weight_grad(dz, h_in, ga[2 * i])
            torch.sum(dz, 0, out=ga[2 * i + 1])
            if i > 0:
                dh = torch.mm(dz, p[2 * i], out=self._buf("actor_grad", i, h_in.shape, h_in))
                dz = activation_backward_(dh, h_in, self.actor_act)
        total = loss_critic + loss_actor + (bc_diag["loss_bc"] if bc_diag else 0.0)
        diag = {
            "loss_softq": loss_softq,
            "loss_value": loss_value,
            "loss_chi2": loss_chi2,
            "loss_actor": loss_actor,
            "entropy": -lp_pi.mean(),
            **bc_diag,
            "expert_reward": reward[:ne].mean(),
            "expert_q": q[:ne].mean(),
        }
        if data["online"]:
            diag["agent_reward"], diag["agent_q"] = reward[ne:].mean(), q[ne:].mean()
        diag["v0"] = v[:ne].mean()
        diag["loss_critic"] = loss_critic
        return total, diag

    def apply(self) -> None:
        """Adam (fused) on the written gradients, then the soft target update."""
        if any(not group.get("fused") for group in self.optimizer.param_groups):  # load_state_dict reset it
            self.refresh()
        self.grads.install()
        self.optimizer.step()
        if self.use_target:
            torch._foreach_lerp_(self.q_targets, self.q_params, self.tau)

    def refresh(self) -> None:
        """Switch the Adam groups to the fused kernel (also after ``optimizer.load_state_dict``)."""
        for group in self.optimizer.param_groups:
            group["fused"] = True
            group["foreach"] = None
