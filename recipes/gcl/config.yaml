# Guided Cost Learning (Finn, Levine & Abbeel 2016, arXiv:1603.00448) on the shipped expert demonstrations.
#   python recipes/gcl/train.py                                    # Pendulum-v1, PPO, 150k env steps
#   python recipes/gcl/train.py lcr_weight=0.1 mono_weight=0.1     # with the paper's regularisers
#   python recipes/gcl/train.py policy_optimizer=trpo
#   python recipes/gcl/train.py env=HalfCheetah-v5 num_demos=25 total_frames=3000000 num_envs=4 frames_per_batch=4000
env: Pendulum-v1
seed: 0
device: cpu
num_threads: 1
num_demos: 10            # first N shipped episodes (training)
demo_root: null          # directory of experts (default: assets/experts)
demo_path: null          # your own demo directory (README "Your own demonstrations"); overrides the shipped demos
total_frames: 150000
horizon: null            # H of the trajectories compared by the cost loss; null = the env's time limit
# collection: auto = lean for gymnasium ids, torchrl for dm_control/... and others;
#   lean = GymVectorCollector (gymnasium ids, exact resume); torchrl = TorchRL Collector (any env);
#   multisync = TorchRL MultiSyncCollector, num_workers processes; ray = TorchRL RayCollector, num_workers Ray actors
#   (pip install -e ".[ray]"; local on 127.0.0.1 unless ray_address); async = TorchRL MultiAsyncCollector, one worker
#   collecting during the update (batches one update stale). All but lean restart episodes on resume.
# frames_per_batch = num_envs * H keeps every episode inside one batch (one sampling policy per trajectory).
collector: auto          # auto | lean | torchrl | multisync | ray | async
num_envs: 8
num_workers: null         # multisync / ray: worker processes, each steps num_envs // num_workers envs (null: 1)
ray_address: null         # ray: an existing cluster ("<head-ip>:6379"); null starts a local instance on 127.0.0.1
frames_per_batch: 1600
# policy and value networks (observation_norm input: frozen statistics of the demos)
hidden_sizes: [64, 64]
activation: tanh         # tanh | relu
init_log_std: 0.0        # state-independent log-std of the tanh-Gaussian policy
init_policy: random      # random | bc (Algorithm 1, line 1: "from demonstrations", the BC fit of demo_density)
gamma: 0.95
gae_lambda: 0.95
normalize_advantage: true
loss_critic_type: l2     # l2 | l1 | smooth_l1
policy_optimizer: ppo    # ppo (torchrl ClipPPOLoss) | trpo (torchrl_irl TRPOLoss)
# PPO (ClipPPOLoss arguments + the minibatch loop)
lr: 3.0e-4
clip_epsilon: 0.2
critic_coeff: 0.5
ppo_epochs: 10
minibatch_size: 64
max_grad_norm: 0.5
ppo_fast_path: true
# TRPO (TRPOLoss arguments + the value fit)
max_kl: 0.02
damping: 0.1
cg_iters: 10
backtrack_iters: 10
backtrack_coeff: 0.8
critic_lr: 1.0e-3
critic_epochs: 5
critic_minibatch_size: 64
# cost network (CostNetwork arguments)
cost_inputs: state_action   # state_action: c(x, u) | state: c(x)
cost_head: mlp              # mlp | quadratic (the paper's ||A y(x) + b||^2 + w_u ||u||^2)
cost_hidden_sizes: [64, 64]
# cost loss (GCLCostLoss arguments) and Algorithm 2
lcr_weight: 0.0             # g_lcr, local constant rate along demos
mono_weight: 0.0            # g_mono, monotonic progress along demos
mono_offset: 1.0
append_demos: true          # Algorithm 2, line 4
cost_lr: 1.0e-3
cost_weight_decay: 0.0
num_cost_updates: 10        # K of Algorithm 2, per collected batch
demo_batch_size: 10         # demonstrations per cost step
sample_batch_size: 32       # background trajectories drawn from D_samp per cost step
cost_max_grad_norm: 10.0
# sampler (Algorithm 1, line 6). null: RL on -c, the policy_optimizer above (PPO/TRPO). ilqr: trajectory
#   optimisation, iLQR on c(x, u) from ilqr_conditions initial states, linear-Gaussian controllers
#   N(u_t + K_t dx_t, temperature * Q_uu^-1) sampled in the env, their exact densities in the importance weights
#   (torchrl_irl.trainers.gcl_ilqr; Pendulum-v1: analytic model, InvertedPendulum-v5: MuJoCo finite differences).
#   The ilqr_* keys below are read with sampler=ilqr only; null takes the value in brackets.
sampler: null                    # null | ilqr
ilqr_conditions: null            # initial conditions, one controller each [4]
ilqr_samples_per_condition: null # env rollouts per condition and iteration [5]
ilqr_iterations: null            # iLQR iterations per GCL iteration, warm-started [10]; the first runs 5x
ilqr_temperature: null           # Sigma_t = temperature * Q_uu^-1 (1: the MaxEnt-LQR covariance) [1.0]
ilqr_max_std: null               # cap on the controllers' action std [0.125 x the action range]
ilqr_init: null                  # first controls: bc (the demo BC policy rolled through the model), zeros [bc]
# importance weights (SampleBank arguments)
proposal: mixture           # mixture: all past policies (balance heuristic) | own: the policy that sampled each one
demo_density: bc            # bc: a BC policy fitted to the demos is their density | sampler: the sampler mixture only
demo_density_steps: 1000
demo_density_batch_size: 256
# sampler reward (CostReward + LearnedReward arguments): r = -c(x, u) - entropy_weight * log pi(u|x)
entropy_weight: 0.1         # alpha; 1.0 is the exact MaxEnt objective of the sampler update, 0 plain RL on -c
reward_normalize: standard  # none | standard | scale
reward_clip: null
allow_variable_horizon: false  # terminations: absorbing steps of learned cost (torchrl_irl.data.trajectories)
# evaluation (deterministic policy, true env reward, expert-normalised score) and reward recovery
eval_interval: 16000
eval_episodes: 5
final_eval_episodes: 10
video: false             # a rendered deterministic episode in TensorBoard (MuJoCo ids; headless: apt-get install libosmesa6)
video_max_steps: null      # null: 200 steps
heldout_demos: 10           # last N shipped episodes, never trained on, for the reward-correlation metric
random_episodes: 10         # random-policy episodes for the reward-correlation metric
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 16000  # env steps between checkpoints (both samplers; sampler=ilqr: after the iteration crossing it)
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
progress: true
