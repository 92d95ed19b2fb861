# Train an expert with TorchRL (SAC for continuous actions, PPO for discrete) and export it.
# python recipes/expert/train.py env=HalfCheetah-v5 total_frames=100000
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
agent:  # Which algorithm, and the networks and discount both share.
  algo: auto  # auto: sac for continuous actions, ppo for discrete
  hidden_sizes: [256,256]  # actor and critic MLP widths
  gamma: 0.99  # discount
collector:  # TorchRL's Collector on one env (random exploration); the run's frame budget.
  total_frames: 20000  # env steps of the whole run
  frames_per_batch: 1000  # SAC: env steps per collected batch
sac:  # TorchRL's SACLoss (two Q-nets, learned temperature) on a uniform replay (continuous actions).
  init_random_frames: 5000  # uniformly random actions before the first update
  utd_ratio: 1.0  # gradient steps per collected frame
  batch_size: 256  # replay rows per gradient step
  buffer_size: 300000  # replay capacity (checkpoints store the filled rows only)
  lr: 0.0003  # Adam step size
  tau: 0.005  # target-network soft update
  sac_fast_path: true  # the same SACLoss step on plain tensors (tests/trainers check it equal)
ppo:  # TorchRL's ClipPPOLoss with GAE (discrete actions).
  frames_per_batch: 2048  # [ppo_frames_per_batch] env steps per batch
  epochs: 10  # [ppo_epochs] passes over each batch
  minibatch_size: 64  # [ppo_minibatch_size] rows per gradient step
  lr: 0.0003  # [ppo_lr] Adam step size
  entropy_coeff: 0.0  # [ppo_entropy_coeff] entropy bonus
  gae_lambda: 0.95  # GAE lambda
  clip_epsilon: 0.2  # ratio clip
eval:  # Deterministic evaluation on the env's reward (3 episodes during training).
  interval: 2000  # [eval_interval] env steps between evaluations (the export judges the curve from them: at least 4)
  episodes: 10  # [eval_episodes] episodes of the export's (or the final) evaluation
export:  # The exported expert: weights, demonstrations, metadata.json.
  enabled: true  # [export] export the expert at the end (false: evaluate it instead)
  export_dir: null  # null: the user's experts, read before the shipped ones ($TORCHRL_IRL_ASSETS, else the user data dir)
  num_demo_episodes: 25  # deterministic demonstration episodes written
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 10000  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
