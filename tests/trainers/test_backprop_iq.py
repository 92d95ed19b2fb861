"""The written-out IQ-Learn step (trainers/backprop_iq.py) against IQLearnLoss + Adam + SoftUpdate on whole updates."""

from __future__ import annotations

import logging

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import SoftUpdate

from torchrl_irl.objectives import IQLearnLoss
from torchrl_irl.trainers.backprop_iq import WrittenOutIQLearn
from torchrl_irl.trainers.iq_learn import IQLearnUpdate, iq_learn_networks, iq_optimizer

OBS, ACT = 17, 6  # HalfCheetah's shapes
HIDDEN = (32, 32)
TOL = 1e-5  # float32: other matmul groupings, gradient formulas and the fused Adam kernel


def _update(bound: float = 1.0, *, fast: bool, hidden=HIDDEN, **loss_kwargs) -> IQLearnUpdate:
    """The update as recipes/iq_learn/train.py builds it (networks from iq_learn_networks, one Adam group each)."""
    torch.manual_seed(0)
    nets = iq_learn_networks(Bounded(-bound, bound, shape=(ACT,)), OBS, hidden_sizes=hidden, gamma=0.99, alpha=0.05)
    loss = IQLearnLoss(nets.qvalue, nets.actor, gamma=0.99, alpha=0.05, **loss_kwargs)
    optim = iq_optimizer(loss, critic_lr=1e-3, actor_lr=3e-4)
    target = SoftUpdate(loss, tau=0.05) if loss.use_target_network else None
    return IQLearnUpdate(loss, optim, target, fast_path=fast)


def _group(n: int, g: torch.Generator, bound: float) -> TensorDict:
    """Transitions where terminated and truncated differ (some of each, never both)."""
    flags = torch.randint(0, 4, (n, 1), generator=g)
    nxt = {"observation": torch.randn(n, OBS, generator=g), "terminated": flags == 1, "truncated": flags == 2}
    action = (torch.rand(n, ACT, generator=g) * 2 - 1) * bound * 0.999
    return TensorDict({"observation": torch.randn(n, OBS, generator=g), "action": action, "next": nxt}, [n])


def _batch(seed: int, bound: float, online: bool) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    batch = TensorDict(expert=_group(48, g, bound))
    if online:
        batch["agent"] = _group(64, g, bound)  # unequal sizes: the expert weight N / N_E is not 2
    return batch


def _max_diff(a: dict, b: dict) -> float:
    worst = 0.0
    assert a.keys() == b.keys()
    for key in a:
        x, y = a[key], b[key]
        if isinstance(x, dict):
            worst = max(worst, _max_diff(x, y))
        elif isinstance(x, torch.Tensor):
            assert x.shape == y.shape, key
            worst = max(worst, (x.float() - y.float()).abs().max().item() if x.numel() else 0.0)
    return worst


def _run_both(
    steps: int, bound: float = 1.0, *, online: bool = True, swap_flags: bool = False, on_bound: bool = False, **kwargs
):
    ref, fast = _update(bound, fast=False, **kwargs), _update(bound, fast=True, **kwargs)
    assert ref.fast is None and fast.fast is not None
    metrics = []
    for i in range(steps):
        batch = _batch(i, bound, online)
        if on_bound:  # expert actions on the tanh bounds: clamped for log π (clamped_fraction > 0)
            batch["expert", "action"][:5, 0] = bound
            batch["expert", "action"][5:8, 1] = -bound
        torch.manual_seed(1000 + i)
        m_ref = ref.step(batch)
        if swap_flags:
            nxt = [batch[k]["next"] for k in batch.keys()]
            for nx in nxt:
                nx["terminated"], nx["truncated"] = nx["truncated"].clone(), nx["terminated"].clone()
        torch.manual_seed(1000 + i)
        metrics.append((m_ref, fast.step(batch)))
    return ref, fast, metrics


def _states(update: IQLearnUpdate) -> dict:
    return {"loss": update.loss.state_dict(), "optim": update.optimizer.state_dict()["state"]}


CASES = [
    {"value_loss": "value", "regularizer": "all"},  # the online recipe's setting
    {"value_loss": "value", "regularizer": "expert"},
    # value/value_expert without the χ² term and with a target network: the output bias's gradient is exactly zero
    # (−E_expert[1] + E[1]), so Adam turns rounding noise into full steps on both paths; these have a real gradient
    {"value_loss": "v0", "regularizer": "none"},
    {"value_loss": "value", "regularizer": "none", "use_target_network": False},
    {"value_loss": "value_expert", "regularizer": "expert"},
    {"value_loss": "v0", "regularizer": "all"},
    {"value_loss": "value", "regularizer": "all", "use_target_network": False},
    {"value_loss": "value_expert", "regularizer": "expert", "use_target_network": False},
    {"value_loss": "v0", "regularizer": "expert", "use_target_network": False, "regularizer_alpha": 0.1},
    {"value_loss": "value", "regularizer": "all", "bc_coef": 0.5},
    {"value_loss": "value_expert", "regularizer": "expert", "bc_coef": 2.0, "use_target_network": False},
]


@pytest.mark.parametrize("kwargs", CASES, ids=lambda k: "-".join(map(str, k.values())))
def test_whole_updates_equal_iqlearnloss_adam_softupdate(kwargs):
    ref, fast, metrics = _run_both(6, **kwargs)
    assert _max_diff(_states(ref), _states(fast)) < TOL
    moved = _max_diff(ref.loss.state_dict(), _update(fast=False, **kwargs).loss.state_dict())
    assert moved > 100 * TOL  # the updates did move the parameters
    for m_ref, m_fast in metrics:
        assert m_ref.keys() == m_fast.keys()
        for key in m_ref:
            assert m_fast[key] == pytest.approx(m_ref[key], rel=1e-4, abs=1e-5), key


@pytest.mark.parametrize(
    "bound,online,hidden,bc_coef",
    [(2.0, True, HIDDEN, 0.0), (1.0, False, HIDDEN, 0.0), (1.0, True, (80, 72), 0.0), (2.0, True, HIDDEN, 1.0)],
    ids=["affine-bounds", "offline", "wide", "bc-affine-bounds"],
)
def test_whole_updates_equal_on_other_bounds_offline_and_widths(bound, online, hidden, bc_coef):
    kwargs = {"value_loss": "value" if online else "value_expert", "regularizer": "all", "bc_coef": bc_coef}
    ref, fast, metrics = _run_both(6, bound, online=online, hidden=hidden, **kwargs)
    assert _max_diff(_states(ref), _states(fast)) < TOL
    for m_ref, m_fast in metrics:
        assert m_ref == pytest.approx(m_fast, rel=1e-4, abs=1e-5)


def test_behavioural_cloning_with_expert_actions_on_the_bounds():
    kwargs = {"value_loss": "value", "regularizer": "all", "bc_coef": 1.0}
    ref, fast, metrics = _run_both(6, 2.0, on_bound=True, **kwargs)
    assert _max_diff(_states(ref), _states(fast)) < TOL
    for m_ref, m_fast in metrics:
        assert m_ref["train/clamped_fraction"] == m_fast["train/clamped_fraction"] == pytest.approx(8 / 48)
        assert m_fast["train/expert_log_prob"] == pytest.approx(m_ref["train/expert_log_prob"], rel=1e-4)


def test_equality_test_sees_a_swapped_terminated_flag():
    ref, fast, _ = _run_both(3, swap_flags=True, value_loss="value", regularizer="all")
    assert _max_diff(_states(ref), _states(fast)) > 100 * TOL


def test_unsupported_settings_fall_back_with_the_reason(caplog):
    loss = _update(fast=False, value_loss="value", regularizer="all").loss
    sgd = torch.optim.SGD(loss.parameters(), lr=1e-3)
    with caplog.at_level(logging.INFO, logger="torchrl_irl.trainers.iq_learn"):
        update = IQLearnUpdate(loss, sgd, SoftUpdate(loss, tau=0.05), fast_path=True)
    assert update.fast is None
    assert any("SGD" in r.getMessage() and "stepping IQLearnLoss" in r.getMessage() for r in caplog.records)
    update.step(_batch(0, 1.0, True))  # IQLearnLoss steps it
    assert WrittenOutIQLearn.unsupported(loss, iq_optimizer(loss, critic_lr=1e-3, actor_lr=1e-3), None) is not None
    assert "SGD" in WrittenOutIQLearn.unsupported(loss, torch.optim.SGD(loss.parameters(), lr=1.0), None)
    with pytest.raises(TypeError, match="WrittenOutIQLearn: "):
        WrittenOutIQLearn(update.loss, sgd, update.target_update)


def test_discrete_soft_q_is_not_covered():
    from torchrl.data import Categorical

    nets = iq_learn_networks(Categorical(3), 4, hidden_sizes=(8,), gamma=0.99, alpha=0.01)
    loss = IQLearnLoss(nets.qvalue, gamma=0.99, alpha=0.01)
    reason = WrittenOutIQLearn.unsupported(
        loss, iq_optimizer(loss, critic_lr=1e-3, actor_lr=1e-3), SoftUpdate(loss, tau=0.05)
    )
    assert reason is not None and "discrete" in reason


def test_non_finite_batch_skips_the_step_and_leaves_parameters():
    update = _update(fast=True, value_loss="value", regularizer="all")
    before = {k: v.clone() for k, v in update.loss.state_dict().items()}
    batch = _batch(0, 1.0, True)
    batch["expert", "observation"][0, 0] = float("nan")
    update.step(batch)
    assert update.guard.skipped == 1
    assert _max_diff(before, dict(update.loss.state_dict())) == 0.0
