# Guided Policy Search (deck ``000_…``; Levine & Koltun 2013, Levine & Abbeel 2014) by dual gradient descent.
# python recipes/gps/train.py                               # Pendulum-v1 swing-up, analytic model, ~1 min
# python recipes/gps/train.py env=InvertedPendulum-v5       # MuJoCo finite-difference derivatives
# python recipes/gps/train.py env=Reacher-v5 num_conditions=32
# python recipes/gps/train.py env=InvertedPendulum-v5 dynamics=lg
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
gps:  # The budget and the trajectory step: one trajectory per initial condition (env.reset(seed=seed*1000+i)).
  num_iterations: 8  # GPS iterations (the natural budget)
  total_frames: null  # cap on env samples (dynamics=lg only; the model-based runs use none)
  num_conditions: 16  # initial conditions, one optimised trajectory each
  horizon: null  # null: the env's episode length (it depends on the env; InvertedPendulum: 250)
  initial_guess: auto  # auto: Pendulum an energy-pumping rollout, others zeros
  ilqr_iterations: 5  # iLQR iterations per trajectory step (warm-started)
  first_ilqr_iterations: 100  # iLQR iterations of the first trajectory step (from the initial guess)
  coupling: true  # false: iLQR on the task cost alone, no multipliers: BC of the iLQR trajectories
dynamics:  # The model iLQR differentiates.
  kind: model  # [dynamics] model: Pendulum torch equations, MuJoCo mjd_transitionFD | lg: fitted linear-Gaussian
  lg_samples: 20  # lg: rollouts per condition and iteration
  lg_noise: 0.1  # lg: exploration noise on the controls
  lg_tracking: false  # lg: the rollouts' feedback is a frozen-time LQR of the fit so far
dual:  # Augmented Lagrangian: rho_k = min(rho_init * rho_growth^k, rho_max); dual step lambda += dual_lr * residual.
  rho_init: 1.0  # initial penalty weight
  rho_growth: 1.5  # penalty growth per iteration
  rho_max: 100.0  # penalty cap
  dual_lr: null  # null: dual_lr = rho (method of multipliers); 0: no dual step
policy:  # A deterministic MLP on the env observation and its supervised step.
  hidden_sizes: [64,64]  # MLP widths (tanh)
  normalize_observations: true  # standardise with statistics of the first iteration's pairs (frozen)
  lr: 0.003  # Adam step size
  policy_epochs: 30  # passes over the pairs per iteration
  augment_samples: 0  # extra pairs per (x_t, u_t): x_t + noise labelled u_t + K_t noise
  augment_noise: 0.0  # std of that noise
  minibatch_size: 256  # pairs per gradient step
eval:  # The policy alone and the iLQR controller, from held-out resets (seeds 10000 + seed * 100 + i).
  episodes: 10  # [eval_episodes] held-out initial states
  interval: 1  # [eval_interval] iterations between evaluations of the policy alone (0: final only)
  ilqr_iterations: 100  # [eval_ilqr_iterations] iLQR iterations of the reference controller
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
