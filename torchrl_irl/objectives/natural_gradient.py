"""The natural-gradient numerics of :class:`~torchrl_irl.objectives.trpo.TRPOLoss`.

Flat gradients, Fisher-vector products of the mean KL (by double back-propagation for any actor, and in closed
form — Gauss–Newton, one JVP and one VJP — for tanh-MLP Gaussian actors) and conjugate gradient. Public so that
each can be tested, and reused, on its own; :mod:`torchrl_irl.objectives.trpo` re-exports them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import NamedTuple

import torch
from tensordict import TensorDictBase

from torchrl_irl.modules import TanhMLP, TensorActor

logger = logging.getLogger(__name__)

__all__ = ["ConjugateGradientResult", "GaussNewtonFisher", "conjugate_gradient", "fisher_vector_product", "flat_grad"]


# --------------------------------------------------------------------------------------------------------------
# Small numerical helpers (public so that they can be tested on their own)
# --------------------------------------------------------------------------------------------------------------


def flat_grad(
    output: torch.Tensor,
    params: Sequence[torch.Tensor],
    *,
    retain_graph: bool | None = None,
    create_graph: bool = False,
) -> torch.Tensor:
    """Gradient of a scalar ``output`` w.r.t. ``params``, concatenated into one flat vector.

    Parameters that ``output`` does not depend on get zeros (rather than an error), so the vector always has
    ``sum(p.numel() for p in params)`` entries in the order of ``params``. ``.grad`` fields are left untouched.

    Examples:
        >>> w = torch.nn.Parameter(torch.tensor([1.0, 2.0]))
        >>> flat_grad((w**2).sum(), [w])
        tensor([2., 4.])
    """
    grads = torch.autograd.grad(
        output, list(params), retain_graph=retain_graph, create_graph=create_graph, allow_unused=True
    )
    return torch.cat(
        [(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params, strict=True)]
    )


def fisher_vector_product(
    kl_grad: torch.Tensor,
    params: Sequence[torch.Tensor],
    vector: torch.Tensor,
    *,
    damping: float = 0.0,
) -> torch.Tensor:
    """Damped Fisher-vector product :math:`(F + \\lambda I) v` by double back-propagation.

    With ``kl_grad`` :math:`= \\nabla_\\theta \\bar D_{KL}(\\theta_{old} \\| \\theta)` built with
    ``create_graph=True`` (see :func:`flat_grad`), :math:`F v = \\nabla_\\theta (\\text{kl\\_grad}^\\top v)`:
    the Hessian of the mean KL at :math:`\\theta_{old}`, which equals the Fisher information matrix there, applied
    to ``v`` without ever forming the matrix. The graph of ``kl_grad`` is retained so the function can be called
    once per conjugate-gradient iteration.

    Args:
        kl_grad: flat gradient of the mean KL, with its graph (``create_graph=True``).
        params: the parameters ``kl_grad`` was taken with respect to, in the same order.
        vector: the flat vector ``v`` (treated as a constant).

    Keyword Args:
        damping: :math:`\\lambda`, added as :math:`\\lambda v` (Tikhonov damping, keeps the system positive definite).

    Examples:
        >>> theta = torch.nn.Parameter(torch.tensor([0.0, 0.0]))
        >>> kl = 0.5 * (torch.tensor([1.0, 3.0]) * theta**2).sum()  # Hessian diag(1, 3)
        >>> g = flat_grad(kl, [theta], create_graph=True)
        >>> fisher_vector_product(g, [theta], torch.tensor([1.0, 1.0]), damping=0.1)
        tensor([1.1000, 3.1000])
    """
    vector = vector.detach()
    hvp = flat_grad((kl_grad * vector).sum(), params, retain_graph=True)
    return hvp + damping * vector


class ConjugateGradientResult(NamedTuple):
    """Output of :func:`conjugate_gradient`."""

    solution: torch.Tensor
    residual_norm_sq: torch.Tensor
    iterations: int


def conjugate_gradient(
    Avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    *,
    max_iters: int = 10,
    residual_tol: float = 1e-10,
) -> ConjugateGradientResult:
    """Solve :math:`A x = b` for a symmetric positive-definite ``A`` given only ``Avp(v) = A v``.

    Plain conjugate gradient from :math:`x_0 = 0`, stopping after ``max_iters`` matrix-vector products or once
    the squared residual :math:`r^\\top r` falls below ``residual_tol`` (the criterion of the authors' code).
    Stops early, with a warning, if a direction of non-positive curvature shows that ``A`` is not positive
    definite (add damping).

    Returns:
        :class:`ConjugateGradientResult` with ``solution`` :math:`x`, ``residual_norm_sq`` :math:`r^\\top r` of the
        recursive residual and the number of ``iterations`` (matrix-vector products) used.

    Examples:
        >>> A = torch.tensor([[4.0, 1.0], [1.0, 3.0]])
        >>> res = conjugate_gradient(lambda v: A @ v, torch.tensor([1.0, 2.0]), max_iters=2)
        >>> torch.allclose(A @ res.solution, torch.tensor([1.0, 2.0]), atol=1e-6)
        True
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rdotr = r.dot(r)
    iters = 0
    for _ in range(max_iters):
        if rdotr <= residual_tol:
            break
        Ap = Avp(p)
        pAp = p.dot(Ap)
        if not torch.isfinite(pAp) or pAp <= 0:
            logger.warning(
                "conjugate_gradient: non-positive curvature p^T A p = %.3g after %d iterations; A is not "
                "positive definite (increase damping). Returning the current iterate.",
                float(pAp),
                iters,
            )
            break
        iters += 1
        alpha = rdotr / pAp
        x = x + alpha * p
        r = r - alpha * Ap
        new_rdotr = r.dot(r)
        p = r + (new_rdotr / rdotr) * p
        rdotr = new_rdotr
    return ConjugateGradientResult(x, rdotr, iters)


class GaussNewtonFisher:
    """Closed-form Fisher-vector products of a tanh-MLP Gaussian policy with a state-independent log-std.

    For ``make_actor(..., activation="tanh", state_dependent_scale=False)`` (``loc = MLP(s)``,
    ``σ = max(exp θ, lb)``) the mean KL's Hessian at :math:`\\theta_{old}` is the Gauss-Newton matrix

    .. math::

        F = \\frac1N \\sum_n J_n^\\top \\mathrm{diag}(\\sigma^{-2}) J_n \\;\\oplus\\; 2\\,\\mathrm{diag}([e^{\\theta} \\ge lb]),

    with :math:`J_n = \\partial\\,loc(s_n) / \\partial w` the mean network's Jacobian: the KL's gradient in
    ``(loc, log σ)`` vanishes at the old policy, so the second-order term of the chain rule drops, and the KL of two
    Gaussians has Hessian :math:`\\sigma^{-2}` in ``loc``, 2 in ``log σ`` and no cross term there. ``F v`` is then one
    forward-mode pass (:meth:`~torchrl_irl.modules.TanhMLP.jvp`) and one backward pass through the mean network, on
    activations computed once per policy step, instead of a double back-propagation through the KL per
    conjugate-gradient iteration. ``tests/objectives/test_trpo.py`` checks it against :func:`fisher_vector_product`.

    Args:
        actor: the :class:`~torchrl_irl.modules.TensorActor` of the policy.
        params: the policy parameters in :meth:`TRPOLoss.policy_parameters` order.

    Raises:
        TypeError: for another actor (:meth:`unsupported` says why).
    """

    def __init__(self, actor: TensorActor, params: Sequence[torch.Tensor]) -> None:
        reason = self.unsupported(actor, params)
        if reason is not None:
            raise TypeError(f"GaussNewtonFisher: {reason}.")
        self.in_key = actor.in_key
        self.mlp = TanhMLP(actor.net[0])
        head = actor.net[1]
        self.log_std, self.scale_lb = head.state_independent_scale, float(head.scale_lb)
        order = {id(p): i for i, p in enumerate(params)}
        offsets = [0]
        for p in params:
            offsets.append(offsets[-1] + p.numel())
        self._numel = offsets[-1]
        self._slices = [(offsets[order[id(p)]], p.numel(), p.shape) for p in [*self.mlp.parameters(), self.log_std]]

    @staticmethod
    def unsupported(actor: TensorActor, params: Sequence[torch.Tensor]) -> str | None:
        """Why the closed form does not apply (``None`` if it does)."""
        net = actor.net
        reason = actor.gaussian_head_unsupported()
        if reason is not None:
            return reason
        head = net[1]
        reason = TanhMLP.unsupported(net[0])
        if reason is not None:
            return reason
        owned = [*TanhMLP(net[0]).parameters(), head.state_independent_scale]
        if sorted(map(id, owned)) != sorted(map(id, params)):
            return "the policy parameters are not exactly the MLP's and the log-std"
        return None

    @torch.no_grad()
    def products(self, tensordict: TensorDictBase, damping: float) -> Callable[[torch.Tensor], torch.Tensor]:
        """``v ↦ (F + damping·I) v`` at the current parameters, over the rows of ``tensordict``."""
        obs = tensordict.get(self.in_key)
        obs = obs.reshape(-1, obs.shape[-1])
        _, inputs = self.mlp.forward(obs)
        raw_scale = self.log_std.exp()
        loc_weight = raw_scale.clamp_min(self.scale_lb).square().reciprocal() / obs.shape[0]  # σ⁻² / N
        log_std_weight = 2.0 * (raw_scale >= self.scale_lb).to(obs.dtype)
        mlp_slices, (theta_offset, theta_numel, _) = self._slices[:-1], self._slices[-1]

        @torch.no_grad()
        def fvp(vector: torch.Tensor) -> torch.Tensor:
            vector = vector.detach()
            out = torch.empty(self._numel, dtype=vector.dtype, device=vector.device)
            tangents = [vector[o : o + n].view(shape) for o, n, shape in mlp_slices]
            grads = [out[o : o + n].view(shape) for o, n, shape in mlp_slices]
            d_loc = self.mlp.jvp(inputs, tangents)
            self.mlp.backward(d_loc * loc_weight, inputs, grads)
            theta = slice(theta_offset, theta_offset + theta_numel)
            torch.mul(vector[theta], log_std_weight, out=out[theta])
            return out.add_(vector, alpha=damping) if damping else out

        return fvp
