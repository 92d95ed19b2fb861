# Guided Policy Search (dual gradient descent: iLQR trajectories <-> supervised policy <-> multipliers).
#   python recipes/gps/train.py                                   # Pendulum-v1 swing-up, analytic model (~1 min)
#   python recipes/gps/train.py env=InvertedPendulum-v5           # MuJoCo finite-difference derivatives
#   python recipes/gps/train.py env=Reacher-v5 num_conditions=32
#   python recipes/gps/train.py env=InvertedPendulum-v5 dynamics=lg   # fitted linear-Gaussian dynamics
env: Pendulum-v1
seed: 0
device: cpu
num_threads: 1
iterations: 8              # GPS iterations (the natural budget)
total_frames: null         # cap on env samples (dynamics=lg only; the model-based runs use none): stop once passed
# trajectories: one per initial condition, drawn by env.reset(seed=seed * 1000 + i)
num_conditions: 16
horizon: null              # default: the env's episode length (InvertedPendulum: 250, see README)
initial_guess: auto        # auto (Pendulum: energy-pumping rollout; others: zeros) | zeros
dynamics: model            # model (Pendulum: torch equations; MuJoCo: mjd_transitionFD) | lg (fitted linear-Gaussian)
lg_samples: 20             # dynamics=lg: rollouts per condition and iteration
lg_noise: 0.1              # dynamics=lg: exploration noise on the controls
lg_tracking: false         # dynamics=lg: the rollouts' feedback is a frozen-time LQR of the fit so far (false: the last backward pass's gains, open loop at first)
ilqr_iterations: 5         # per trajectory step (warm-started)
first_ilqr_iterations: 100 # the first trajectory step (from the initial guess)
# augmented Lagrangian: rho_k = min(rho_init * rho_growth^k, rho_max); dual step lambda += dual_lr * residual
# the penalty adds rho * I to iLQR's Q_uu: a rho far above the cost's control curvature (Pendulum: 0.002) shrinks the
# tau-step's feedback gains (logged: feedback_gain_norm) before the policy is trained; with dynamics=lg, which barely
# moves the trajectory back, start weak: rho_init=0.01 rho_growth=3 (README, benchmarks/gps.py pendulum_lg_rho_schedule)
rho_init: 1.0
rho_growth: 1.5
rho_max: 100.0
dual_lr: null              # null: dual_lr = rho (method of multipliers); 0: no dual step (penalty only)
coupling: true             # false: iLQR on the task cost alone, no multipliers: BC of the iLQR trajectories (ablation)
# policy (deterministic MLP on the env observation) and its supervised step
hidden_sizes: [64, 64]
normalize_observations: true   # standardise with statistics of the first iteration's pairs (frozen)
lr: 3.0e-3
policy_epochs: 30
augment_samples: 0         # extra pairs per (x_t, u_t): x_t + noise labelled by the iLQR feedback u_t + K_t noise
augment_noise: 0.0
minibatch_size: 256
# evaluation: the policy alone and the iLQR controller, from held-out resets (seeds 10000 + seed * 100 + i)
eval_episodes: 10
eval_interval: 1           # iterations between evaluations of the policy alone (0: final only)
eval_ilqr_iterations: 100
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 1     # iterations
resume: false
progress: true
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
