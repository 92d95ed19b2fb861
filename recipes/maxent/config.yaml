# Tabular inverse RL on grid worlds: MaxEnt, causal MaxEnt, Deep MaxEnt IRL and apprenticeship learning.
# python recipes/maxent/train.py                                  # Deep MaxEnt, 32x32 objectworld
# python recipes/maxent/train.py algo=linear features=discrete num_demos=16
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The grid world, exact dynamics and its true reward (the learner never reads it).
  id: objectworld  # [env] the world
  seed: 0  # seeds the world, the demos and the reward network
  grid_size: 32  # cells per side
  horizon: 50  # decisions per trajectory
  discount: 1.0  # discount of the DP
  wind: 0.3  # probability of a random action (Levine et al. 2011)
  features: continuous  # objectworld: continuous | discrete; gridworld: onehot | coordinates
  num_objects: null  # objectworld: null is grid_size^2 / 16
  num_colours: 2  # objectworld: object colours
  dtype: float64  # the DP's dtype
demos:  # The expert's demonstrations, sampled exactly from its policy.
  num_demos: 64  # trajectories
  expert: optimal  # optimal: value iteration (Levine et al. 2011) | soft
learner:  # The IRL algorithm and its optimisation (natural budget: iterations, one backward + forward pass each).
  algo: deep  # linear (Ziebart 2008) | causal (Ziebart 2010) | deep (Wulfmeier 2016) | apprenticeship (Abbeel & Ng)
  num_iterations: 200  # iterations of the whole run
  lr: 0.05  # linear / causal: Adam step size
  deep_lr: 0.01  # deep: Adam step size
  weight_decay: 0.0001  # deep: L2 on the network weights
  reward_l2: 0.01  # deep: L2 on the reward table, keeps the reward bounded with few demos
  hidden_sizes: [32,32]  # deep: reward network widths
  deep_variant: causal  # deep: the backward pass
  start: demos  # condition on the demos' start states, or the MDP's p0
  epsilon: 0.001  # apprenticeship: stop when the margin t <= epsilon
eval:  # The EVD against the true reward (exact, no sampling).
  interval: 25  # [eval_interval] EVD every k iterations
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 50  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
