# DAgger: BC on the initial demos, then rounds of (β-mixture rollouts → expert labels → aggregate → BC).
# python recipes/dagger/train.py env=Pendulum-v1 num_demos=1 num_rounds=5 frames_per_round=1000
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # The initial expert episodes D_0 (round 0 = BC on them).
  num_demos: 1  # initial expert episodes
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
collector:  # How each round's rollouts are collected (the shared collector names; DAgger takes torchrl | multisync).
  kind: torchrl  # [collector] torchrl: TorchRL's Collector in this process | multisync: num_workers processes
  num_envs: 1  # vectorised envs (PointMassNav-v0 only; gymnasium envs: 1)
  num_workers: null  # multisync: worker processes (null: 1; PointMassNav-v0: num_envs split)
  frames_per_round: 1000  # env steps sampled with π_i and labelled by the expert, per round
  frames_per_batch: null  # collector batch (one expert call each); null: one batch per round
  total_frames: null  # if set, the budget instead of num_rounds: total_frames / frames_per_round
dagger:  # The rounds, the β schedule and the policy returned.
  num_rounds: 5  # rounds after the initial fit
  beta_schedule: expert_first  # β_i
  beta: null  # constant: β (needed there, refused elsewhere)
  beta_start: null  # linear: β_1 (null: 1)
  beta_end: null  # linear: β_num_rounds (null: 0)
  beta_p: null  # exponential: β_i = p^(i-1) (needed there, refused elsewhere)
  warm_start: true  # continue from the last round's weights (false: re-initialise each round)
  selection: return  # validation criterion for the returned policy
  agreement_tol: 0.05  # continuous actions agree within this fraction of the action range
optim:  # BC after each aggregation (natural budget: gradient steps).
  num_steps_initial: 2000  # gradient steps of round 0
  num_steps_per_round: 1000  # gradient steps after each aggregation
  batch_size: 256  # rows per gradient step
  lr: 0.001  # Adam step size
  loss_type: auto  # auto: continuous: mse on the deterministic action; discrete: cross_entropy
  entropy_coeff: 0.001  # policy entropy bonus
  l2_coeff: 0.0  # weight decay on the policy
policy:  # The learner.
  kind: auto  # [policy] auto: branched if the env has a command
  hidden_sizes: [256,256]  # MLP widths
  head_sizes: [64]  # branched policy: hidden sizes of each command's head
  normalize_obs: true  # frozen statistics from the initial demos, shared by env, demos and rounds
eval:  # Validation every round (same start states) and the final evaluation (other seeds).
  episodes: 5  # [eval_episodes] validation episodes per round
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
  max_episode_steps: 1000  # rollouts stop here if the env has no time limit of its own
  eval_bc_baseline: true  # also evaluate the round-0 policy (BC on the same demos) on the final seeds
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 1  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
