"""HumanCompatibleAI ``imitation`` 1.0.1's preference comparisons on Pendulum-v1 or HalfCheetah: the baseline of
preferences.py.

Runs in its OWN virtual environment (imitation pins gymnasium 0.29 and stable-baselines3 2.2; HalfCheetah needs
MuJoCo there too, the same version as the library's venv, and imageio, which gymnasium 0.29's MuJoCo envs import)::

    python3 -m venv /work/venv-imitation
    /work/venv-imitation/bin/pip install "imitation==1.0.1" "mujoco==4.2.0" imageio
    /work/venv-imitation/bin/python benchmarks/imitation_preferences.py --seed 0 --total-timesteps 61440
    /work/venv-imitation/bin/python benchmarks/imitation_preferences.py --env HalfCheetah-v4 --gamma 0.99 ...

gymnasium 0.29 has HalfCheetah-v4, not v5 (v5 changed arguments and info names, not the model, reward or
observation): ``--rollout-check`` prints a seeded rollout, which benchmarks/preferences.py compares step for step
with HalfCheetah-v5's in the library's venv before it runs anything.

imitation's own parts, with the settings of ``recipes/preference`` where both have one:

* agent: ``stable_baselines3.PPO("MlpPolicy")`` on a ``DummyVecEnv`` of 8 envs, ``n_steps=256`` (2048 frames per
  round), ``batch_size=64``, ``n_epochs=10``, ``learning_rate=3e-4``, ``clip_range=0.2``, ``vf_coef=0.5``,
  ``ent_coef=0``, ``max_grad_norm=0.5``, ``gamma=0.95`` (``--gamma``), ``gae_lambda=0.95``, 64×64 tanh
  networks;
* reward: ``BasicRewardNet`` r̂(s, a) 64×64 ReLU inside ``NormalizedRewardNet(RunningNorm)`` (the recipe's running
  ``standard`` normalisation), ``BasicRewardTrainer`` (AdamW 1e-3, batches of 32, 3 epochs, ``CrossEntropyRewardLoss``);
* queries: ``RandomFragmenter``, ``SyntheticGatherer(temperature=1)``, fragments of 50 steps,
  ``initial_comparison_frac=0.1``, ``initial_epoch_multiplier=4``, ``query_schedule="hyperbolic"``,
  ``transition_oversampling=1``.

imitation trains the agent ``num_iterations + 1`` times (once per schedule entry), so ``num_iterations`` is
``total_timesteps / 2048 - 1`` and ``train`` is given ``num_iterations · 2048`` steps: the agent then takes exactly
``total_timesteps`` learning steps, one 2048-frame round per reward update, as the recipe. Every ``env.step`` of the
8 training envs is counted (``env_steps``): the agent's, and the extra rollouts imitation makes when its buffer holds
fewer transitions than a round's fragments need. Final score: 10 deterministic episodes (seeds 20000+) on the env
reward. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

FRAMES_PER_ROUND = 2048
NUM_ENVS = 8


class StepCounter(gym.Wrapper):
    """Counts every step of the wrapped env, in a list shared by all the envs of the run."""

    def __init__(self, env: gym.Env, counter: list[int]) -> None:
        super().__init__(env)
        self.counter = counter

    def step(self, action):
        self.counter[0] += 1
        return self.env.step(action)


def rollout_check(env_id: str, steps: int = 1000) -> dict:
    """One rollout of ``env_id`` from a fixed state with seeded uniform actions: observations, rewards, flags.

    benchmarks/preferences.py runs it here and in the library's venv, on the env each side trains on (gymnasium 0.29
    has HalfCheetah-v4, the library's gymnasium HalfCheetah-v5), and records whether the two agree step for step.
    Needs gymnasium and numpy only.
    """
    env = gym.make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    u.set_state(np.linspace(-0.1, 0.1, u.model.nq), np.linspace(0.1, -0.1, u.model.nv))
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        rows.append([*np.asarray(obs, dtype=np.float64).tolist(), float(r), float(term), float(trunc)])
    return {"env": env_id, "gymnasium": gym.__version__, "dt": float(u.dt), "horizon": env.spec.max_episode_steps,
            "rows": rows}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-timesteps", type=int, default=61440)
    p.add_argument("--total-comparisons", type=int, default=400)
    p.add_argument("--fragment-length", type=int, default=50)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--gamma", type=float, default=0.95, help="PPO discount (the recipe's gamma)")
    p.add_argument("--rollout-check", action="store_true", help="print one seeded random-action rollout and exit")
    args = p.parse_args()
    if args.rollout_check:
        print(json.dumps(rollout_check(args.env)))  # noqa: T201 - the driver reads this line
        return
    import imitation  # here: --rollout-check runs in the library's venv too
    import stable_baselines3
    from imitation.algorithms import preference_comparisons as pc
    from imitation.data.wrappers import RolloutInfoWrapper
    from imitation.rewards.reward_nets import BasicRewardNet, NormalizedRewardNet
    from imitation.util.networks import RunningNorm
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    t0, c0 = time.perf_counter(), time.process_time()

    steps = [0]
    venv = DummyVecEnv([lambda: RolloutInfoWrapper(StepCounter(gym.make(args.env), steps)) for _ in range(NUM_ENVS)])
    venv.seed(args.seed)
    base = BasicRewardNet(venv.observation_space, venv.action_space, hid_sizes=(64, 64))
    reward_net = NormalizedRewardNet(base, RunningNorm)
    agent = PPO(
        "MlpPolicy",
        venv,
        n_steps=FRAMES_PER_ROUND // NUM_ENVS,
        batch_size=64,
        n_epochs=10,
        learning_rate=3e-4,
        clip_range=0.2,
        vf_coef=0.5,
        ent_coef=0.0,
        max_grad_norm=0.5,
        gamma=args.gamma,
        gae_lambda=0.95,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    generator = pc.AgentTrainer(algorithm=agent, reward_fn=reward_net, venv=venv, exploration_frac=0.0, rng=rng)
    model = pc.PreferenceModel(base)
    trainer = pc.BasicRewardTrainer(model, pc.CrossEntropyRewardLoss(), rng=rng, batch_size=32, epochs=3, lr=1e-3)
    num_iterations = args.total_timesteps // FRAMES_PER_ROUND - 1
    algo = pc.PreferenceComparisons(
        generator,
        base,
        num_iterations=num_iterations,
        fragmenter=pc.RandomFragmenter(warning_threshold=0, rng=rng),
        preference_gatherer=pc.SyntheticGatherer(temperature=1.0, rng=rng),
        reward_trainer=trainer,
        fragment_length=args.fragment_length,
        transition_oversampling=1,
        initial_comparison_frac=0.1,
        initial_epoch_multiplier=4,
        query_schedule="hyperbolic",
    )
    result = algo.train(total_timesteps=num_iterations * FRAMES_PER_ROUND, total_comparisons=args.total_comparisons)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0

    env = gym.make(args.env)
    returns = []
    for ep in range(10):
        obs, _ = env.reset(seed=args.seed + 20_000 + ep)
        done, total = False, 0.0
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total += float(r)
            done = term or trunc
        returns.append(total)
    out = {
        "impl": "imitation",
        "env": args.env,
        "seed": args.seed,
        "total_comparisons": args.total_comparisons,
        "queries": len(algo.dataset),
        "num_iterations": num_iterations,
        "agent_timesteps": int(agent.num_timesteps),
        "env_steps": steps[0],
        "final_eval_return": float(np.mean(returns)),
        "final_eval_return_std": float(np.std(returns)),
        "reward_accuracy": float(result["reward_accuracy"]),
        "wall_s": wall,
        "cpu_s": cpu,
        "versions": {
            "imitation": imitation.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gym.__version__,
            "torch": torch.__version__,
        },
    }
    print(json.dumps(out))  # noqa: T201 - the driver reads this line


if __name__ == "__main__":
    main()
