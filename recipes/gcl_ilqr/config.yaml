# Guided Cost Learning (Finn, Levine & Abbeel 2016, arXiv:1603.00448) with the trajectory-optimising sampler.
# python recipes/gcl_ilqr/train.py                                   # Pendulum-v1, analytic model, 40k env steps
# python recipes/gcl_ilqr/train.py ilqr_init=zeros                   # first controls zeros instead of the BC fit
# python recipes/gcl_ilqr/train.py env=InvertedPendulum-v5 horizon=100 allow_variable_horizon=true
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # Expert demonstrations: the first num_demos episodes train, the last heldout_demos only score the reward.
  num_demos: 10  # first N episodes of the demo set (training)
  heldout_demos: 10  # last N episodes, never trained on, for the reward-correlation metric
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
sampler:  # The sampler q_k: iLQR on c_θ from fixed initial conditions, linear-Gaussian rollouts in the env.
  total_frames: 40000  # env samples of the whole run
  horizon: null  # H of the compared trajectories (null: the env's time limit, it depends on it)
  conditions: 4  # [ilqr_conditions] initial conditions, one controller each
  samples_per_condition: 5  # [ilqr_samples_per_condition] env rollouts per condition and iteration
  ilqr_iterations: 10  # iLQR iterations per GCL iteration, warm-started; the first runs 5x
  temperature: 1.0  # [ilqr_temperature] Sigma_t = temperature * Q_uu^-1 (1: the MaxEnt-LQR covariance)
  max_std: null  # [ilqr_max_std] cap on the action std (null: 0.125 x the env's action range)
  init: bc  # [ilqr_init] first controls: the demo BC policy rolled through the model | zeros
  allow_variable_horizon: false  # terminations: absorbing steps of learned cost (data.trajectories)
density:  # The rough demo density d̂ (a BC policy; Algorithm 1, line 1: the first controls come from it too).
  demo_density: bc  # bc: a BC policy is the demos' density | sampler: the mixture only
  demo_density_steps: 1000  # BC gradient steps
  demo_density_batch_size: 256  # BC rows per step
  hidden_sizes: [64,64]  # BC policy MLP widths (tanh-Gaussian on observation_norm)
  activation: tanh  # BC policy hidden activation
reward_model:  # The cost network (CostNetwork), its loss (GCLCostLoss) and Algorithm 2.
  cost_inputs: state_action  # state_action: c(x, u) | state: c(x)
  cost_head: mlp  # mlp | quadratic (the paper's ||A y(x) + b||^2 + w_u ||u||^2)
  cost_hidden_sizes: [64,64]  # cost MLP widths
  lcr_weight: 0.0  # g_lcr, local constant rate along demos
  mono_weight: 0.0  # g_mono, monotonic progress along demos
  mono_offset: 1.0  # g_mono's margin
  append_demos: true  # Algorithm 2, line 4: the demos join the background samples
  cost_lr: 0.001  # Adam step size
  cost_weight_decay: 0.0  # Adam weight decay
  num_cost_updates: 10  # K of Algorithm 2, per iteration
  demo_batch_size: 10  # demonstrations per cost step
  sample_batch_size: 32  # background trajectories drawn from D_samp per cost step
  cost_max_grad_norm: 10.0  # gradient-norm clip
eval:  # The iLQR controller planned on the learned cost, on the env's true reward; the reward-correlation metric.
  final_episodes: 10  # [final_eval_episodes] evaluation episodes
  random_episodes: 10  # random-policy episodes for the reward-correlation metric (0: none)
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 16000  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
