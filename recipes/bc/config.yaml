# Behavioural cloning (BC) on the shipped expert demonstrations.
# python recipes/bc/train.py env=HalfCheetah-v5 num_demos=25
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: HalfCheetah-v5  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # Expert demonstrations: the shipped expert's, or your own (TED memmap).
  num_demos: 25  # first N episodes of the demo set
  subsample_every: 1  # keep every k-th transition of each episode (the GAIL paper: 20)
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
policy:  # The policy network.
  hidden_sizes: [256,256]  # MLP widths
  normalize_obs: true  # frozen statistics from the training demos, shared by env and demos
optim:  # The BC objective and its minibatch SGD (natural budget: gradient steps).
  num_steps: 10000  # gradient steps of the whole run
  batch_size: 256  # rows per gradient step, drawn uniformly
  lr: 0.001  # Adam step size
  loss_type: auto  # auto: nll (continuous), cross-entropy
  entropy_coeff: 0.001  # policy entropy bonus
  l2_coeff: 0.0  # weight decay on the policy
  val_fraction: 0.2  # fraction of episodes held out for best-on-validation selection
  val_interval: 500  # gradient steps between validations
  select_metric: auto  # auto: action_mse for continuous actions, loss_bc for discrete
eval:  # Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner).
  interval: 2500  # [eval_interval] env steps (or updates) between evaluations
  episodes: 5  # [eval_episodes] episodes per evaluation
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 2500  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
