"""The batch contract every ``collector=`` choice meets (used in-process and inside the Ray smoke's subprocess)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchrl_irl.envs import NORM_KEY, ObsNormStats, make_env
from torchrl_irl.networks import make_actor

ENV = "Pendulum-v1"
OBS_NORM = ObsNormStats(loc=torch.tensor([0.1, -0.2, 0.3]), scale=torch.tensor([0.7, 0.8, 2.0]))
# What GymVectorCollector (collector=lean) emits, per key: (per-step shape, dtype). Every choice emits at least these.
LEAN_LAYOUT = {
    "observation": ((3,), torch.float32),
    NORM_KEY: ((3,), torch.float32),
    "action": ((1,), torch.float32),
    "action_log_prob": ((), torch.float32),
    ("next", "observation"): ((3,), torch.float32),
    ("next", NORM_KEY): ((3,), torch.float32),
    ("next", "reward"): ((1,), torch.float32),
    ("next", "done"): ((1,), torch.bool),
    ("next", "terminated"): ((1,), torch.bool),
    ("next", "truncated"): ((1,), torch.bool),
    ("next", "episode_reward"): ((1,), torch.float32),
    ("next", "step_count"): ((1,), torch.int64),
}


def make_test_actor(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    spec = make_env(ENV).action_spec_unbatched
    return make_actor(spec, 3, hidden_sizes=(16,), activation="tanh", in_key=NORM_KEY, state_dependent_scale=False)


def set_weights(actor: torch.nn.Module, seed: int) -> None:
    """Overwrite ``actor``'s parameters in place with those of a fresh actor built from ``seed``."""
    with torch.no_grad():
        for p, q in zip(actor.parameters(), make_test_actor(seed).parameters(), strict=True):
            p.copy_(q)


def check_batch(batch: TensorDictBase, actor: torch.nn.Module, *, num_envs: int, steps: int) -> None:
    """Raise ``AssertionError`` unless ``batch`` has lean's TED layout and was collected with ``actor``'s weights."""
    assert tuple(batch.batch_size) == (num_envs, steps), (tuple(batch.batch_size), (num_envs, steps))
    keys = set(batch.keys(True, True))
    for key, (shape, dtype) in LEAN_LAYOUT.items():
        assert key in keys, f"missing {key!r}; have {sorted(map(str, keys))}"
        value = batch.get(key)
        assert tuple(value.shape) == (num_envs, steps, *shape), (key, tuple(value.shape))
        assert value.dtype == dtype, (key, value.dtype, dtype)
    done, term, trunc = (batch.get(("next", k)) for k in ("done", "terminated", "truncated"))
    assert torch.equal(done, term | trunc), "done must equal terminated | truncated"
    # Time runs along dim 1 inside each env row: the next observation is the following step's observation.
    cont = ~done[:, :-1, 0]
    assert torch.equal(batch.get(("next", "observation"))[:, :-1][cont], batch.get("observation")[:, 1:][cont])
    # The normalised observation is written with the shared frozen statistics.
    torch.testing.assert_close(batch.get(NORM_KEY), (batch.get("observation") - OBS_NORM.loc) / OBS_NORM.scale)
    # Collected with the current weights: the stored log-probability is the actor's, now.
    with torch.no_grad():
        log_prob = actor.get_dist(batch).log_prob(batch.get("action"))
    torch.testing.assert_close(log_prob, batch.get("action_log_prob"), rtol=1e-3, atol=1e-3)


def run_contract(collector, actor: torch.nn.Module, *, num_envs: int, steps: int, batches: int = 2) -> int:
    """Iterate ``collector``; before each batch after the first, change the weights and push them. Returns batches."""
    seen = 0
    try:
        for batch in collector:
            check_batch(batch, actor, num_envs=num_envs, steps=steps)
            seen += 1
            set_weights(actor, 100 + seen)  # as a policy update would
            collector.update_policy_weights_()
            if seen == batches:
                break
    finally:
        collector.shutdown()  # also on failure: worker processes left running would hang the interpreter's exit
    return seen
