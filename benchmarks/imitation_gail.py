"""HumanCompatibleAI ``imitation`` 1.0.1's GAIL (SB3 PPO generator), timed per round: the baseline of vs_imitation.py.

Runs in its OWN virtual environment (imitation pins gymnasium 0.29 and stable-baselines3 2.2; it cannot share
torchrl_irl's)::

    python3 -m venv /work/venv-imitation
    /work/venv-imitation/bin/pip install "imitation==1.0.1" "gymnasium[mujoco]==0.29.1"
    /work/venv-imitation/bin/python benchmarks/imitation_gail.py --env HalfCheetah-v4 --rounds 4

Settings are those of benchmarks/throughput.py (HPARAMS), written out for SB3/imitation:

* generator: ``stable_baselines3.PPO("MlpPolicy")`` on a ``DummyVecEnv`` of 8 envs (in-process, as the lean
  collector), ``n_steps=256`` (2048 frames per round), ``batch_size=64``, ``n_epochs=10``, ``learning_rate=3e-4``,
  ``clip_range=0.2``, ``vf_coef=0.5``, ``ent_coef=0``, ``max_grad_norm=0.5``, ``gamma=0.99``, ``gae_lambda=0.95``,
  64×64 tanh policy and value networks (SB3's defaults), advantage normalisation on (SB3's default);
* discriminator: ``BasicRewardNet`` with a ``RunningNorm`` input layer, ``n_disc_updates_per_round=2``,
  ``demo_batch_size=1024`` (1024 expert + 1024 generator samples per update), ``gen_replay_buffer_capacity=2048``;
* demonstrations: 4000 random transitions of the env's shapes (throughput does not depend on what is imitated).

HalfCheetah-v4 is gymnasium 0.29's newest HalfCheetah (v5 came with gymnasium 1.0); both load the same MuJoCo
model, and the raw stepping rate of each is measured beside it as the yardstick. One round = collect 2048 frames +
one PPO update + the discriminator updates. Prints one JSON line: per-round wall and CPU seconds (the first round,
the warm-up, excluded), raw gymnasium steps/s, versions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym
import numpy as np
import torch
from _common import raw_gym_steps_per_s  # _common needs torch and gymnasium only

FRAMES_PER_ROUND = 2048
NUM_ENVS = 8


def main() -> None:
    import imitation
    import stable_baselines3
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.data.types import Transitions
    from imitation.data.wrappers import RolloutInfoWrapper
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util.networks import RunningNorm
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    p = argparse.ArgumentParser()
    p.add_argument("--env", default="HalfCheetah-v4")
    p.add_argument("--rounds", type=int, default=4, help="timed rounds, after one warm-up round")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    venv = DummyVecEnv([lambda: RolloutInfoWrapper(gym.make(args.env)) for _ in range(NUM_ENVS)])
    venv.seed(args.seed)
    obs_space, act_space = venv.observation_space, venv.action_space
    rng = np.random.default_rng(args.seed)
    n = 4000
    demos = Transitions(
        obs=rng.standard_normal((n, *obs_space.shape)).astype(np.float32),
        acts=rng.uniform(act_space.low, act_space.high, (n, *act_space.shape)).astype(np.float32),
        infos=np.array([{}] * n),
        next_obs=rng.standard_normal((n, *obs_space.shape)).astype(np.float32),
        dones=np.zeros(n, dtype=bool),
    )
    learner = PPO(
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
        gamma=0.99,
        gae_lambda=0.95,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.Tanh},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    reward_net = BasicRewardNet(obs_space, act_space, normalize_input_layer=RunningNorm)
    trainer = GAIL(
        demonstrations=demos,
        demo_batch_size=1024,
        gen_replay_buffer_capacity=FRAMES_PER_ROUND,
        n_disc_updates_per_round=2,
        venv=venv,
        gen_algo=learner,
        reward_net=reward_net,
        allow_variable_horizon=True,
        init_tensorboard=False,
    )
    marks = [(time.perf_counter(), time.process_time())]
    trainer.train(
        FRAMES_PER_ROUND * (args.rounds + 1),
        callback=lambda _round: marks.append((time.perf_counter(), time.process_time())),
    )
    wall = [b[0] - a[0] for a, b in zip(marks[1:-1], marks[2:], strict=True)]  # marks[0]->[1]: the warm-up round
    cpu = [b[1] - a[1] for a, b in zip(marks[1:-1], marks[2:], strict=True)]
    raw = raw_gym_steps_per_s(args.env)
    out = {
        "impl": "imitation",
        "env": args.env,
        "frames_per_round": FRAMES_PER_ROUND,
        "round_wall_s": wall,
        "round_cpu_s": cpu,
        "median_wall_s": statistics.median(wall),
        "median_cpu_s": statistics.median(cpu),
        "steps_per_s": FRAMES_PER_ROUND / statistics.median(wall),
        "steps_per_cpu_s": FRAMES_PER_ROUND / statistics.median(cpu),
        "raw_gym_steps_per_s": raw[0],
        "raw_gym_steps_per_cpu_s": raw[1],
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
