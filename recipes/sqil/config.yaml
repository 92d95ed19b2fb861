# SQIL (Reddy et al. 2019, arXiv:1905.11108): soft RL with reward 1 on the demonstrations and 0 on the agent's rows.
# python recipes/sqil/train.py                                   # Pendulum-v1 (SAC), 1 demo
# python recipes/sqil/train.py env=CartPole-v1                   # discrete actions: soft Q-learning
# python recipes/sqil/train.py env=InvertedPendulum-v5           # terminations: absorbing states
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # Expert demonstrations: the shipped expert's, or your own (TED memmap).
  num_demos: 1  # first N episodes of the demo set
  subsample_every: 1  # keep every k-th transition of each episode (the GAIL paper: 20)
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
collector:  # The collector (lean for gymnasium ids, TorchRL's for dm-control); uniform random actions at first.
  kind: auto  # [collector] auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector | torchrl
  num_envs: 1  # envs stepped side by side (a batch is summed over them)
  frames_per_batch: 50  # frames collected between update rounds (summed over num_envs)
  total_frames: 6000  # env steps of the whole run
  init_random_frames: 500  # frames of uniform random actions before the learned policy collects
learner:  # SAC (continuous actions) or soft Q-learning (discrete) on batches of the balanced, labelled replay.
  utd_ratio: 1.0  # learner steps per collected frame after the warm-up
  buffer_size: 100000  # agent replay capacity (checkpoints store the filled rows only)
  batch_size: 128  # rows per learner step, drawn from the replay
  hidden_sizes: [64,64]  # actor and twin-Q MLP widths (discrete: the Q-network's)
  activation: relu  # SAC: actor hidden activation
  gamma: 0.99  # discount
  tau: 0.005  # target networks' soft-update rate
  lr: 0.001  # Adam step size of actor, twin Q and temperature (discrete: of the Q-network)
  alpha_init: 1.0  # SAC: initial entropy temperature (learned to TorchRL's target entropy)
  sac_fast_path: true  # SAC: the same SACLoss objective on plain tensors (tests/trainers check it)
  soft_q_alpha: 0.01  # soft Q-learning (discrete actions): the fixed temperature of softmax(Q/alpha)
  demo_fraction: 0.5  # the demonstrations' share of every batch (SQIL: half)
  absorbing_state: true  # a terminated transition goes to an absorbing state, its own replay row
  allow_variable_horizon: false  # without absorbing_state: accept terminations
eval:  # Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner).
  interval: 1000  # [eval_interval] env steps (or updates) between evaluations
  episodes: 5  # [eval_episodes] episodes per evaluation
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 1000  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
