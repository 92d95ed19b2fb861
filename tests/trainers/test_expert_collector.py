"""The expert recipe's SAC collector with ``actions_only``: the actor's own random actions, only ``action`` written."""

from __future__ import annotations

import torch

from torchrl_irl.envs import make_env
from torchrl_irl.networks import make_actor
from torchrl_irl.trainers.expert import _actions_only, make_rollout_collector


def _collect(actions_only: bool) -> tuple[torch.Tensor, set]:
    torch.manual_seed(0)
    env = make_env("Pendulum-v1", seed=1)
    actor = make_actor(env.action_spec, 3, hidden_sizes=(16,))
    collector = make_rollout_collector(
        env, actor, frames_per_batch=40, total_frames=40, init_random_frames=0, actions_only=actions_only
    )
    torch.manual_seed(7)  # the collector's set-up draws differently: compare from the same generator state
    batch = next(iter(collector))
    collector.shutdown()
    return batch, set(batch.keys())


def test_actions_only_draws_the_actors_actions_and_writes_only_them():
    full, full_keys = _collect(False)
    lean, lean_keys = _collect(True)
    torch.testing.assert_close(lean["action"], full["action"], rtol=0, atol=0)
    torch.testing.assert_close(lean["next", "observation"], full["next", "observation"], rtol=0, atol=0)
    assert {"loc", "scale", "action_log_prob"} <= full_keys
    assert not {"loc", "scale", "action_log_prob"} & lean_keys
    assert full_keys - {"loc", "scale", "action_log_prob"} == lean_keys


def test_actions_only_leaves_other_policies_alone():
    policy = torch.nn.Identity()  # not a make_actor actor: used as given
    assert _actions_only(policy) is policy
