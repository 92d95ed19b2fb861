"""Best-on-validation selection in ``BCTrainer``: which metric, and that the kept actor is the argmin."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict

from torchrl_irl.envs import make_env
from torchrl_irl.networks import make_actor
from torchrl_irl.objectives import BehaviorCloningLoss
from torchrl_irl.trainers.base import TrainerHooks
from torchrl_irl.trainers.bc import BCTrainer, validation_metrics


def _data(env_id: str, n: int = 64, seed: int = 0) -> tuple[torch.nn.Module, TensorDict, TensorDict]:
    torch.manual_seed(seed)
    env = make_env(env_id, seed=seed)
    obs_dim = env.observation_spec["observation"].shape[-1]
    actor = make_actor(env.action_spec, obs_dim, hidden_sizes=(16,))
    td = env.rollout(n, break_when_any_done=False).select("observation", "action")
    return actor, td[: n // 2].clone(), td[n // 2 :].clone()


def _run(actor, train, val, select_metric: str):
    loss = BehaviorCloningLoss(actor)
    best = copy.deepcopy(actor)
    history: list[dict] = []
    trainer = BCTrainer(
        loss,
        train,
        val,
        torch.optim.Adam(loss.parameters(), lr=3e-2),
        num_steps=60,
        batch_size=16,
        best_actor=best,
        val_interval=5,
        select_metric=select_metric,
        generator=torch.Generator().manual_seed(0),
        hooks=TrainerHooks(log=lambda m, step: history.append({"step": step, **m}), progress=False),
    )
    trainer.train()
    return loss, best, trainer.state, history


@pytest.mark.parametrize("select_metric", ["auto", "action_mse", "loss_bc"])
def test_best_actor_is_the_argmin_of_the_selection_metric(select_metric):
    actor, train, val = _data("Pendulum-v1")
    loss, best, state, history = _run(actor, train, val, select_metric)
    key = "validation/loss_bc" if select_metric == "loss_bc" else "validation/action_mse"
    values = [h[key] for h in history]
    i = min(range(len(values)), key=values.__getitem__)
    assert state.best_step == history[i]["step"]
    assert state.best_val_loss == pytest.approx(values[i])
    # The kept actor really is the selected one: its validation metric reproduces the logged value.
    metric = key.split("/")[1]
    assert validation_metrics(BehaviorCloningLoss(best), val)[metric] == pytest.approx(values[i], rel=1e-5)


def test_auto_selects_on_cross_entropy_for_discrete_actions():
    actor, train, val = _data("CartPole-v1")
    _, _, state, history = _run(actor, train, val, "auto")
    assert "validation/action_mse" not in history[0]
    assert state.best_val_loss == pytest.approx(min(h["validation/loss_bc"] for h in history))


def test_bad_select_metric_raises():
    actor, train, val = _data("CartPole-v1")
    with pytest.raises(ValueError, match="select_metric.*'nope'"):
        _run(actor, train, val, "nope")
    with pytest.raises(ValueError, match="action_mse exists only for continuous"):
        _run(actor, train, val, "action_mse")


def test_validation_metrics_do_not_depend_on_reduction_or_chunking():
    actor, _, val = _data("Pendulum-v1")
    ref = validation_metrics(BehaviorCloningLoss(actor), val)
    for reduction, chunk in [("sum", 7), ("none", 5), ("mean", 3)]:
        got = validation_metrics(BehaviorCloningLoss(actor, reduction=reduction), val, chunk=chunk)
        assert got["loss_bc"] == pytest.approx(ref["loss_bc"], rel=1e-5)
        assert got["action_mse"] == pytest.approx(ref["action_mse"], rel=1e-5)


def test_empty_validation_set_is_refused():
    actor, train, val = _data("Pendulum-v1")
    with pytest.raises(ValueError, match="val: the validation set is empty"):
        _run(actor, train, val[:0], "auto")
