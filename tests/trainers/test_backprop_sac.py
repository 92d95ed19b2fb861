"""The written-out SAC step (trainers/backprop_sac.py) against TorchRL's SACLoss + Adam + SoftUpdate on whole updates."""

from __future__ import annotations

import warnings

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_irl.networks import make_actor, make_qvalue
from torchrl_irl.trainers.backprop_sac import WrittenOutSAC
from torchrl_irl.trainers.dac_data import ABSORBING_KEY, DAC_OBS_KEY, make_dac_qvalue
from torchrl_irl.trainers.updates_sac import SACUpdate

OBS, ACT = 17, 6  # HalfCheetah's shapes
HIDDEN = (32, 32)


def _sac(
    bound: float = 1.0,
    *,
    seed: int = 0,
    dac: bool = False,
    activation: str = "relu",
    critic_activation: str = "tanh",
    hidden: tuple[int, ...] = HIDDEN,
    lr: float = 1e-3,
):
    """SACLoss as the expert recipe builds it (reduction="none" and DAC's absorbing critic for ``dac``)."""
    torch.manual_seed(seed)
    spec = Bounded(-bound, bound, shape=(ACT,))
    in_key = "observation_norm" if dac else "observation"
    actor = make_actor(spec, OBS, hidden_sizes=hidden, activation=activation, in_key=in_key)
    if dac:
        qvalue = make_dac_qvalue(OBS, ACT, hidden_sizes=hidden)
    else:
        qvalue = make_qvalue(spec, OBS, hidden_sizes=hidden, activation=critic_activation)
    kwargs = {"reduction": "none", "scalar_output_mode": "exclude"} if dac else {}
    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", action_spec=spec, **kwargs)
    loss.make_value_estimator(gamma=0.99)
    target = SoftUpdate(loss, tau=0.05)
    optim = torch.optim.Adam(loss.parameters(), lr=lr)
    return loss, optim, target


def _batch(n: int, seed: int, bound: float = 1.0, *, dac: bool = False) -> TensorDict:
    """Replay rows where terminated and truncated differ (some of each, never both)."""
    g = torch.Generator().manual_seed(seed)
    obs, next_obs = torch.randn(n, OBS, generator=g), torch.randn(n, OBS, generator=g)
    flags = torch.randint(0, 4, (n, 1), generator=g)
    terminated, truncated = flags == 1, flags == 2
    nxt = {
        "observation": next_obs,
        "reward": torch.randn(n, 1, generator=g),
        "terminated": terminated,
        "truncated": truncated,
        "done": terminated | truncated,
    }
    root = {"observation": obs, "action": (torch.rand(n, ACT, generator=g) * 2 - 1) * bound * 0.999}
    if dac:
        absorbing = torch.rand(n, 1, generator=g) < 0.2
        next_absorbing = absorbing | (torch.rand(n, 1, generator=g) < 0.2)
        root |= {"observation_norm": obs, DAC_OBS_KEY: torch.cat([obs * ~absorbing, absorbing.float()], -1)}
        root[ABSORBING_KEY] = absorbing
        nxt |= {"observation_norm": next_obs, DAC_OBS_KEY: torch.cat([next_obs, next_absorbing.float()], -1)}
    return TensorDict({**root, "next": nxt}, [n])


def _reference_step(loss, optim, target, batch, *, soft_update: bool = True) -> None:
    out = loss(batch)
    total = out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]
    optim.zero_grad(set_to_none=True)
    total.backward()
    optim.step()
    if soft_update:
        target.step()


def _max_diff(a: dict, b: dict) -> float:
    """Largest absolute difference over the tensors of two (nested) state dicts with the same layout."""
    worst = 0.0
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            worst = max(worst, _max_diff(x, y))
        elif isinstance(x, torch.Tensor):
            assert x.shape == y.shape, key
            worst = max(worst, (x.float() - y.float()).abs().max().item() if x.numel() else 0.0)
        elif isinstance(x, list):
            assert len(x) == len(y)
            worst = max([worst, *(_max_diff(u, v) for u, v in zip(x, y, strict=True) if isinstance(u, dict))])
    return worst


def _states(loss, optim) -> dict:
    return {"loss": loss.state_dict(), "optim": optim.state_dict()["state"]}


TOL = 1e-5  # float32: other matmul groupings and gradient formulas (measured: <= 5e-7 after ten updates)


def _run_both(bound: float, steps: int, *, swap_flags: bool = False, skip_soft=False, **kwargs):
    ref, fast = _sac(bound, **kwargs), _sac(bound, **kwargs)
    step = WrittenOutSAC(*fast)
    assert step._adam is not None  # the fused kernel, as the recipes run it
    for i in range(steps):
        batch = _batch(64, seed=i, bound=bound)
        torch.manual_seed(1000 + i)
        _reference_step(*ref, batch, soft_update=not skip_soft)
        if swap_flags:
            nxt = batch["next"]
            nxt["terminated"], nxt["truncated"] = nxt["truncated"].clone(), nxt["terminated"].clone()
        torch.manual_seed(1000 + i)
        step.step(batch)
    return ref, fast


@pytest.mark.parametrize(
    "bound,activation,critic_activation,hidden",
    [
        (1.0, "relu", "tanh", HIDDEN),
        (2.0, "relu", "tanh", HIDDEN),
        (1.0, "tanh", "tanh", HIDDEN),
        (1.0, "relu", "relu", HIDDEN),
        (1.0, "relu", "tanh", (80, 72)),  # layers wide enough for the other weight-gradient form
    ],
)
def test_whole_updates_equal_sacloss_adam_softupdate(bound, activation, critic_activation, hidden):
    """Ten updates from the same seed and batches: parameters, temperature, target critics, Adam moments and step
    counts of the written-out step equal TorchRL's SACLoss + Adam + SoftUpdate (the 2.0 bound: the affine map;
    tanh and ReLU critics; the first layers' narrow and the hidden layers' wide weight-gradient products)."""
    kwargs = {"activation": activation, "critic_activation": critic_activation, "hidden": hidden}
    ref, fast = _run_both(bound, 10, **kwargs)
    start = _sac(bound, **kwargs)[0].state_dict()
    moved = _max_diff(start, fast[0].state_dict())
    assert moved > 1e-3  # the parameters did move
    for key in ("log_alpha", "target_qvalue_network_params.module.0.weight"):
        assert not torch.equal(start[key], fast[0].state_dict()[key]), f"{key} did not move"
    assert _max_diff(_states(*ref[:2]), _states(*fast[:2])) < TOL
    for r, f in zip(ref[1].state_dict()["state"].values(), fast[1].state_dict()["state"].values(), strict=True):
        assert r["step"] == f["step"] == 10


def test_equality_test_sees_a_swapped_terminated_flag_and_a_skipped_target_update():
    """The comparison above fails when the fast step bootstraps on truncated instead of terminated, or when the
    target critics are not soft-updated: the differences are orders of magnitude above its tolerance."""
    ref, fast = _run_both(1.0, 3, swap_flags=True)
    assert _max_diff(_states(*ref[:2]), _states(*fast[:2])) > 100 * TOL
    ref, fast = _run_both(1.0, 5, skip_soft=True)
    assert _max_diff(ref[0].state_dict(), fast[0].state_dict()) > 10 * TOL


def test_dac_masked_updates_equal_sacupdate():
    """DAC: SACUpdate's absorbing-row masking (out of the actor and temperature losses, in the critic's) with
    gradient clipping, on whole updates, through SACUpdate itself with and without the fast path."""
    ref_loss, ref_optim, ref_target = _sac(dac=True)
    fast_loss, fast_optim, fast_target = _sac(dac=True)
    ref = SACUpdate(ref_loss, ref_optim, ref_target, replay=None, max_grad_norm=1.0, fast_path=False)
    fast = SACUpdate(fast_loss, fast_optim, fast_target, replay=None, max_grad_norm=1.0, fast_path=True)
    assert ref.fast is None and fast.fast is not None
    for i in range(8):
        batch = _batch(64, seed=i, dac=True)
        assert batch[ABSORBING_KEY].any()
        torch.manual_seed(1000 + i)
        out_ref = ref.step(batch.clone())
        torch.manual_seed(1000 + i)
        out_fast = fast.step(batch.clone())
        for key in out_ref:
            torch.testing.assert_close(out_fast[key], out_ref[key], rtol=1e-4, atol=1e-4)
    assert ref.steps == fast.steps == 8
    assert _max_diff(_states(ref_loss, ref_optim), _states(fast_loss, fast_optim)) < TOL


def test_unsupported_configurations_are_named():
    loss, optim, target = _sac()
    assert WrittenOutSAC.unsupported(loss, optim, target) is None
    assert "Adam" in WrittenOutSAC.unsupported(loss, torch.optim.SGD(loss.parameters(), lr=1.0), target)
    smooth = SACLoss(loss.actor_network, make_qvalue(Bounded(-1, 1, shape=(ACT,)), OBS, hidden_sizes=HIDDEN))
    smooth.make_value_estimator(gamma=0.99)
    reason = WrittenOutSAC.unsupported(smooth, torch.optim.Adam(smooth.parameters()), SoftUpdate(smooth, tau=0.1))
    assert "loss_function" in reason
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(TypeError, match="WrittenOutSAC: "):
            WrittenOutSAC(smooth, torch.optim.Adam(smooth.parameters()), SoftUpdate(smooth, tau=0.1))


def test_prioritised_replay_weights_are_refused():
    """SACLoss weights its losses by a batch's priority weights; the written-out step does not, so it refuses them."""
    step = WrittenOutSAC(*_sac())
    batch = _batch(8, seed=0)
    batch["priority_weight"] = torch.ones(8)
    with pytest.raises(ValueError, match="priority_weight"):
        step.step(batch)


@pytest.mark.parametrize("critic_activation", ["tanh", "relu"])
@pytest.mark.parametrize("chosen", ["mixed", "all-first", "all-second"])
def test_actor_rows_action_gradient_through_the_chosen_critic(critic_activation, chosen):
    """``_q_action_grad`` (each actor row back-propagated through the critic its min chose, rows grouped by critic)
    equals autograd's ``∂/∂a Σ_r −w_r Q_{k_r}(s_r, a_r)``, also when one critic is chosen by no row."""
    loss, optim, target = _sac(critic_activation=critic_activation, hidden=(24, 20))
    step = WrittenOutSAC(loss, optim, target)
    b = 16
    g = torch.Generator().manual_seed(0)
    obs, action = torch.randn(b, OBS, generator=g), torch.rand(b, ACT, generator=g) * 2 - 1
    w = torch.rand(b, generator=g)
    argmin = {"mixed": torch.randint(0, 2, (b,), generator=g), "all-first": torch.zeros(b, dtype=torch.long)}.get(
        chosen, torch.ones(b, dtype=torch.long)
    )
    with torch.no_grad():
        x = torch.cat([obs, obs], 0), torch.cat([action, action], 0)
        _, q_inputs = step._q_forward(torch.cat(x, -1), step.q_params, "q")
        got = step._q_action_grad(q_inputs, argmin, w, b, ACT)
    a = action.clone().requires_grad_(True)
    params = [p.detach() for p in step.q_params]
    h = torch.cat([obs, a], -1).unsqueeze(0).expand(2, b, OBS + ACT)
    for i in range(len(params) // 2):
        h = torch.baddbmm(params[2 * i + 1].unsqueeze(1), h, params[2 * i].transpose(1, 2))
        if i < len(params) // 2 - 1:
            h = h.relu() if critic_activation == "relu" else h.tanh()
    q = h.squeeze(-1)  # [2, b]
    (-(w * q.gather(0, argmin.unsqueeze(0)).squeeze(0)).sum()).backward()
    torch.testing.assert_close(got, a.grad, rtol=1e-5, atol=1e-6)


def test_replay_tensors_are_the_sampled_batch_tensors():
    """Read straight from the storage, the rows and tensors are those of ``batch_tensors(replay.sample())`` with the
    same generator state; a replay with a transform is left to ``sample()`` (``None``)."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    step = WrittenOutSAC(*_sac())
    replay = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=32)
    replay.extend(_batch(70, seed=3))
    for seed in range(3):
        torch.manual_seed(seed)
        want = step.batch_tensors(replay.sample())
        torch.manual_seed(seed)
        got = step.replay_tensors(replay)
        assert got.keys() == want.keys()
        for key in want:
            assert torch.equal(got[key], want[key]), key
    transformed = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=32, transform=lambda td: td)
    transformed.extend(_batch(10, seed=4))
    assert step.replay_tensors(transformed) is None
