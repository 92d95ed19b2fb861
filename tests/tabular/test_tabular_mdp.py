"""FiniteMDP construction, transition layouts, worlds, demonstrations, the TorchRL env view, and bad inputs."""

from __future__ import annotations

import math

import pytest
import torch

from torchrl_irl.tabular import (
    Demonstrations,
    FiniteMDP,
    FiniteMDPEnv,
    MaxEntIRL,
    ProjectionApprenticeship,
    binaryworld,
    gridworld,
    objectworld,
    sample_trajectories,
    soft_value_iteration,
    soft_visitation,
    state_action_visitation,
    uniform_policy,
)

pytestmark = pytest.mark.usefixtures("one_thread")


def random_dense(s: int, a: int, *, density: float = 0.5, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    p = torch.rand(s, a, s, generator=g, dtype=torch.float64)
    p = p * (torch.rand(s, a, s, generator=g) < density)
    p[..., 0] += 1e-3  # every row has mass somewhere
    return p / p.sum(-1, keepdim=True)


def dense_backup(p: torch.Tensor, reward: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return reward.unsqueeze(-1) + torch.einsum("sat,t->sa", p, v)


class TestLayouts:
    @pytest.mark.filterwarnings("ignore:Sparse CSR tensor support is in beta")
    @pytest.mark.parametrize("layout", ["dense", "coo3", "coo2", "csr"])
    def test_inputs_round_trip(self, layout):
        p = random_dense(7, 3)
        if layout == "dense":
            t = p
        elif layout == "coo3":
            t = p.to_sparse()
        elif layout == "coo2":
            t = p.reshape(21, 7).to_sparse()
        else:
            t = p.reshape(21, 7).to_sparse_csr()
        mdp = FiniteMDP(t, features=torch.eye(7), horizon=4)
        torch.testing.assert_close(mdp.dense_transitions(), p)
        torch.testing.assert_close(mdp.sparse_transitions().to_dense(), p.reshape(21, 7))

    @pytest.mark.parametrize("case", ["padded", "scatter", "shared"])
    def test_operators_match_dense(self, case):
        if case == "padded":
            p = random_dense(9, 3, density=0.3, seed=1)
        elif case == "scatter":  # K = 2 slots (state 0 or stay) but state 0 has in-degree 9 > 2K: scatter-add
            p = torch.zeros(9, 3, 9, dtype=torch.float64)
            p[:, :, 0] = torch.tensor([0.2, 0.5, 0.9], dtype=torch.float64)
            p[torch.arange(9), :, torch.arange(9)] += 1 - p[:, :, 0]
        else:
            p = gridworld(3, wind=0.3).dense_transitions()
        mdp = FiniteMDP(p, features=torch.eye(9), horizon=3)
        if case == "shared":
            mdp = gridworld(3, wind=0.3)
            assert mdp.shared_successor_probs
        elif case == "scatter":
            assert mdp._pred_flat is None
        else:
            assert mdp._pred_flat is not None and mdp._pred_padded
        g = torch.Generator().manual_seed(0)
        v = torch.randn(9, generator=g, dtype=torch.float64)
        r = torch.randn(9, 3 if case != "shared" else 5, generator=g, dtype=torch.float64)
        dense = mdp.dense_transitions()
        torch.testing.assert_close(mdp.backup(r, v, 0.9), r + 0.9 * torch.einsum("sat,t->sa", dense, v))
        torch.testing.assert_close(
            mdp.log_expected_exp_next(v), torch.logsumexp(torch.log(dense) + v.view(1, 1, -1), -1)
        )
        m = torch.rand(9, mdp.num_actions, generator=g, dtype=torch.float64)
        torch.testing.assert_close(mdp.push_forward(m), torch.einsum("sa,sat->t", m, dense))

    def test_maxent_fast_path_matches_general_path(self):
        """Shared full-support noise takes the per-state-shift BLAS path; it equals the (A, K, S) logsumexp path."""
        fast = objectworld(7, horizon=9, seed=0)
        general = FiniteMDP(
            successors=fast.successors,
            successor_probs=fast.full_successor_probs().clone(),
            features=fast.features,
            horizon=9,
        )
        assert fast._full_support and not general._full_support
        reward = 3.0 * fast.reward  # large enough that successor values differ by many nats
        a = soft_value_iteration(fast, reward, variant="maxent")
        b = soft_value_iteration(general, reward, variant="maxent")
        torch.testing.assert_close(a.values, b.values, rtol=1e-12, atol=1e-10)
        torch.testing.assert_close(a.log_policy, b.log_policy, rtol=1e-12, atol=1e-10)
        torch.testing.assert_close(soft_visitation(fast, a), soft_visitation(general, b), rtol=1e-10, atol=1e-12)

    def test_float32_and_to(self):
        mdp = objectworld(6, seed=0)
        m32 = mdp.to(torch.float32)
        assert m32.successor_probs.dtype == torch.float32 and m32.features.dtype == torch.float32
        r = mdp.reward
        v64 = soft_value_iteration(mdp, r).initial_values
        v32 = soft_value_iteration(m32, r.float()).initial_values
        torch.testing.assert_close(v32.double(), v64, rtol=1e-4, atol=1e-4)


class TestWorlds:
    def test_objectworld_reward_rule(self):
        mdp = objectworld(12, num_objects=10, seed=3)
        n = 12
        cells = mdp.info["object_cells"].tolist()
        outer = mdp.info["outer_colours"].tolist()
        for s in range(n * n):
            r, c = divmod(s, n)

            def nearest(colour, r=r, c=c):
                ds = [math.hypot(r - o // n, c - o % n) for o, oc in zip(cells, outer, strict=True) if oc == colour]
                return min(ds) if ds else math.inf

            d0, d1 = nearest(0), nearest(1)
            expected = 1.0 if (d0 <= 3 and d1 <= 2) else (-1.0 if d0 <= 3 else 0.0)
            assert mdp.reward[s].item() == expected, (s, d0, d1)
            assert mdp.features[s, 0].item() == pytest.approx(min(d0, math.hypot(n - 1, n - 1)))

    def test_objectworld_features_and_determinism(self):
        cont = objectworld(8, seed=1)
        disc = objectworld(8, seed=1, features="discrete")
        assert tuple(cont.features.shape) == (64, 4)
        assert tuple(disc.features.shape) == (64, 4 * 8)
        # the discrete indicator [distance <= d] agrees with the continuous distance
        d = torch.arange(1, 9, dtype=torch.float64)
        torch.testing.assert_close(disc.features.view(64, 4, 8), (cont.features.unsqueeze(-1) <= d).double())
        torch.testing.assert_close(objectworld(8, seed=1).reward, cont.reward)
        assert not torch.equal(objectworld(8, seed=2).reward, cont.reward)

    def test_binaryworld_reward_rule(self):
        mdp = binaryworld(6, seed=0)
        blue = mdp.info["blue"]
        for s in range(36):
            r, c = divmod(s, 6)
            patch = [
                blue[i, j].item() if 0 <= i < 6 and 0 <= j < 6 else 0.0
                for i in range(r - 1, r + 2)
                for j in range(c - 1, c + 2)
            ]
            assert mdp.features[s].tolist() == patch
            count = sum(patch)
            assert mdp.reward[s].item() == (1.0 if count == 4 else -1.0 if count == 5 else 0.0)

    def test_grid_moves(self):
        mdp = gridworld(3, wind=0.0)
        p = mdp.dense_transitions()
        assert p[4, 0, 5] == 1 and p[4, 1, 1] == 1 and p[4, 2, 3] == 1 and p[4, 3, 7] == 1 and p[4, 4, 4] == 1
        assert p[0, 1, 0] == 1  # moving up from the top row stays put


class TestBadInputs:
    def test_non_stochastic_rows(self):
        p = random_dense(4, 2)
        p[2, 1] *= 0.8
        with pytest.raises(ValueError, match=r"transitions: every row .* row \(s=2, a=1\) sums to 0\.8.*Fix"):
            FiniteMDP(p, features=torch.eye(4), horizon=3)

    def test_negative_probability(self):
        p = random_dense(4, 2)
        p[0, 0, 0] = -0.1
        with pytest.raises(ValueError, match="non-negative"):
            FiniteMDP(p, features=torch.eye(4), horizon=3)

    def test_sparse_rows_missing_mass(self):
        p = random_dense(4, 2).reshape(8, 4)
        p[3] = 0.0
        with pytest.raises(ValueError, match=r"row \(s=1, a=1\) sums to 0"):
            FiniteMDP(p.to_sparse_csr(), features=torch.eye(4), horizon=3)

    def test_wrong_transition_shape(self):
        with pytest.raises(
            ValueError, match=r"transitions: expected a dense tensor of shape \(S, A, S\).*got shape \(4, 2, 3\)"
        ):
            FiniteMDP(torch.ones(4, 2, 3) / 3, features=torch.eye(4), horizon=3)

    @pytest.mark.parametrize("shape", [(5, 3), (4,), (4, 3, 2)])
    def test_wrong_feature_shape(self, shape):
        with pytest.raises(
            ValueError, match=r"features: expected state features of shape \(num_states=4, feature_dim\).*got .*Fix"
        ):
            FiniteMDP(random_dense(4, 2), features=torch.ones(shape), horizon=3)

    @pytest.mark.parametrize("horizon", [0, -3, 2.5, True, "10"])
    def test_invalid_horizon(self, horizon):
        with pytest.raises(ValueError, match=r"horizon: expected a positive int .* got .*Fix"):
            FiniteMDP(random_dense(4, 2), features=torch.eye(4), horizon=horizon)

    def test_infinite_horizon_needs_discount(self):
        with pytest.raises(ValueError, match=r"horizon: None .* needs discount < 1, got discount=1\.0.*Fix"):
            FiniteMDP(random_dense(4, 2), features=torch.eye(4), horizon=None)

    @pytest.mark.parametrize("discount", [0.0, 1.5, -1])
    def test_invalid_discount(self, discount):
        with pytest.raises(ValueError, match=r"discount: expected a number in \(0, 1\]"):
            FiniteMDP(random_dense(4, 2), features=torch.eye(4), horizon=3, discount=discount)

    def test_initial_distribution(self):
        with pytest.raises(
            ValueError, match=r"initial_distribution: expected shape \(num_states,\) = \(4,\), got \(3,\)"
        ):
            FiniteMDP(random_dense(4, 2), features=torch.eye(4), horizon=3, initial_distribution=torch.ones(3) / 3)
        with pytest.raises(ValueError, match="initial_distribution: expected a probability vector"):
            FiniteMDP(random_dense(4, 2), features=torch.eye(4), horizon=3, initial_distribution=torch.ones(4))

    def test_successor_slots(self):
        with pytest.raises(ValueError, match=r"successors: state indices must lie in \[0, 2\]"):
            FiniteMDP(
                successors=torch.tensor([[0], [1], [3]]),
                successor_probs=torch.ones(2, 1),
                features=torch.eye(3),
                horizon=2,
            )
        with pytest.raises(ValueError, match="successor_probs: every row"):
            FiniteMDP(
                successors=torch.tensor([[0, 1], [1, 2], [2, 0]]),
                successor_probs=torch.full((2, 2), 0.4),
                features=torch.eye(3),
                horizon=2,
            )

    def test_reward_and_policy_shapes(self):
        mdp = gridworld(3)
        with pytest.raises(ValueError, match=r"reward: expected shape \(num_states,\) = \(9,\) or .* got \(8,\)"):
            soft_value_iteration(mdp, torch.zeros(8))
        with pytest.raises(ValueError, match=r"policy: expected shape .* got \(9, 4\)"):
            state_action_visitation(mdp, torch.full((9, 4), 0.25))
        with pytest.raises(ValueError, match="policy: rows must be probability distributions"):
            state_action_visitation(mdp, torch.full((9, 5), 0.3))

    def test_maxent_variant_needs_undiscounted_finite_horizon(self):
        with pytest.raises(
            ValueError, match=r"variant: 'maxent' .* horizon=None, discount=0\.9.*Fix: use variant='causal'"
        ):
            MaxEntIRL(gridworld(3, horizon=None, discount=0.9), variant="maxent")
        with pytest.raises(ValueError, match="variant: expected 'causal'"):
            soft_value_iteration(gridworld(3), gridworld(3).reward, variant="soft")

    def test_demo_validation(self):
        mdp = gridworld(3, wind=0.0, horizon=4)
        demos = sample_trajectories(mdp, uniform_policy(mdp), 3, generator=torch.Generator().manual_seed(0))
        demos.validate_for(mdp)
        with pytest.raises(ValueError, match=r"demos: trajectories have length 4 but the MDP horizon is 5.*Fix"):
            demos.validate_for(gridworld(3, wind=0.0, horizon=5))
        bad = Demonstrations(demos.states.clone(), demos.actions.clone())
        bad.states[1, 2] = (bad.states[1, 1] + 4) % 9  # not a neighbour with wind 0
        with pytest.raises(ValueError, match=r"demos: trajectory 1 step 1 goes from state .* probability 0"):
            bad.validate_for(mdp)
        bad = Demonstrations(demos.states.clone(), demos.actions.clone())
        bad.actions[0, 0] = 7
        with pytest.raises(ValueError, match=r"demos.actions: indices must lie in \[0, 4\]; trajectory 0 step 0 has 7"):
            bad.validate_for(mdp)
        with pytest.raises(ValueError, match="demos: empty demonstration set"):
            Demonstrations(torch.zeros(0, 4, dtype=torch.long), torch.zeros(0, 4, dtype=torch.long))
        with pytest.raises(ValueError, match=r"states \(2, 4\) and actions \(2, 3\) must have the same shape"):
            Demonstrations(torch.zeros(2, 4, dtype=torch.long), torch.zeros(2, 3, dtype=torch.long))
        with pytest.raises(TypeError, match="demos.states: expected an integer tensor"):
            Demonstrations(torch.zeros(2, 4), torch.zeros(2, 4, dtype=torch.long))

    def test_visitation_mass_checked(self):
        mdp = gridworld(3, horizon=4)
        learner = MaxEntIRL(mdp)
        with pytest.raises(
            ValueError, match=r"demos: a visitation for horizon=4, discount=1\.0 must sum to .* 4, got 1"
        ):
            learner.fit(torch.full((9, 5), 1 / 45, dtype=torch.float64), 1)

    def test_apprenticeship_feature_shape(self):
        with pytest.raises(
            ValueError, match=r"expert_feature_expectations: expected shape \(feature_dim,\) = \(9,\), got \(4,\)"
        ):
            ProjectionApprenticeship(gridworld(3), torch.zeros(4))


def test_demonstrations_statistics_and_tensordict():
    mdp = gridworld(3, horizon=5, discount=0.9)
    demos = sample_trajectories(mdp, uniform_policy(mdp), 4, generator=torch.Generator().manual_seed(1))
    d = demos.state_action_visitation(mdp)
    assert float(d.sum()) == pytest.approx(sum(0.9**t for t in range(5)))
    torch.testing.assert_close(demos.feature_expectations(mdp), d.sum(-1) @ mdp.features)
    assert float(demos.start_distribution(mdp).sum()) == pytest.approx(1.0)
    td = demos.to_tensordict(mdp)
    assert td.shape == (20,)
    assert td["next", "truncated"].sum() == 4 and not td["next", "terminated"].any()
    torch.testing.assert_close(td["next", "state"].view(4, 5)[:, :-1], demos.states[:, 1:])


def test_sampling_is_seeded():
    mdp = objectworld(6, seed=0)
    pi = soft_value_iteration(mdp, mdp.reward).policy
    a = sample_trajectories(mdp, pi, 5, generator=torch.Generator().manual_seed(3))
    b = sample_trajectories(mdp, pi, 5, generator=torch.Generator().manual_seed(3))
    c = sample_trajectories(mdp, pi, 5, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a.states, b.states) and torch.equal(a.actions, b.actions)
    assert not torch.equal(a.states, c.states)


def test_torchrl_env_view():
    from torchrl.envs.utils import check_env_specs

    mdp = gridworld(4, horizon=6)
    env = FiniteMDPEnv(mdp)
    check_env_specs(env)
    env.set_seed(0)
    td = env.rollout(100)
    assert td.shape == (6,)
    assert td["next", "truncated"][-1].all() and not td["next", "terminated"].any()
    # every step follows the MDP: reward of the state, a possible successor
    p = mdp.dense_transitions()
    for step in td:
        assert p[step["state"], step["action"], step["next", "state"]] > 0
        assert step["next", "reward"].item() == mdp.reward[step["state"]].item()
