# GAIL (Ho & Ermon 2016) on the shipped expert demonstrations.
#   python recipes/gail/train.py                         # Pendulum-v1, TRPO, 123k env steps (< 1 min on 2 cores)
#   python recipes/gail/train.py policy_optimizer=ppo    # TorchRL ClipPPOLoss
#   python recipes/gail/train.py env=HalfCheetah-v5 num_demos=25 gamma=0.99 max_kl=0.01 total_frames=3000000 eval_interval=100000
# Defaults (gamma 0.95, max_kl 0.02, lr 1e-3) are tuned for Pendulum-v1; benchmarks/adversarial.py has MuJoCo settings.
env: Pendulum-v1
seed: 0
device: cpu
num_threads: 1
num_demos: 10            # first N shipped episodes
subsample_every: 1       # keep every k-th transition of each episode (the GAIL paper: 20)
demo_root: null          # directory of experts (default: assets/experts)
demo_path: null          # your own demo directory (README "Your own demonstrations"); overrides the shipped demos
total_frames: 122880
# collection: auto = lean for gymnasium ids, torchrl for dm_control/... and others;
#   lean = GymVectorCollector (gymnasium ids, exact resume); torchrl = TorchRL Collector (any env);
#   multisync = TorchRL MultiSyncCollector, num_workers processes; ray = TorchRL RayCollector, num_workers Ray actors
#   (pip install -e ".[ray]"; local on 127.0.0.1 unless ray_address); async = TorchRL MultiAsyncCollector, one worker
#   collecting during the update (batches one update stale). All but lean restart episodes on resume.
collector: auto          # auto | lean | torchrl | multisync | ray | async
num_envs: 8
num_workers: null         # multisync / ray: worker processes, each steps num_envs // num_workers envs (null: 1)
ray_address: null         # ray: an existing cluster ("<head-ip>:6379"); null starts a local instance on 127.0.0.1
frames_per_batch: 2048   # summed over num_envs
# policy and value networks (observation_norm input: frozen statistics of the demos)
hidden_sizes: [64, 64]
activation: tanh         # tanh | relu
init_log_std: 0.0        # state-independent log-std of the tanh-Gaussian policy
gamma: 0.95
gae_lambda: 0.95
normalize_advantage: true
loss_critic_type: l2     # l2 | l1 | smooth_l1
policy_optimizer: trpo   # trpo (torchrl_irl TRPOLoss, as the GAIL paper) | ppo (torchrl ClipPPOLoss)
# entropy_coeff: for PPO a positive value turns on ClipPPOLoss's entropy_bonus (and its TensorDict path instead
#   of the tensor fast path; H is then a one-sample estimate of the tanh-squashed policy's entropy); for TRPO it is
#   the surrogate's bonus c_H · H(π) with H the base Gaussian's analytic entropy (TRPOLoss entropy_coeff).
entropy_coeff: 0.0        # policy entropy bonus, GAIL's λH(π), >= 0 (0: off)
# PPO (ClipPPOLoss arguments + the minibatch loop)
lr: 3.0e-4
clip_epsilon: 0.2
critic_coeff: 0.5
ppo_epochs: 10
minibatch_size: 64
max_grad_norm: 0.5
ppo_fast_path: true      # same ClipPPOLoss objective on plain tensors (tests/trainers check the equivalence)
ppo_compile: false       # torch.compile the fast path (one-off compilation; see benchmarks/throughput.py)
# TRPO (TRPOLoss arguments + the value fit)
max_kl: 0.02
damping: 0.1
cg_iters: 10
backtrack_iters: 10
backtrack_coeff: 0.8
critic_lr: 1.0e-3
critic_epochs: 5
critic_minibatch_size: 64
# discriminator (GAILDiscriminatorLoss arguments)
discriminator_inputs: state_action   # state_action | state | state_next_state
discriminator_hidden_sizes: [64, 64]
discriminator_lr: 3.0e-4
num_discriminator_updates: 4
discriminator_batch_size: 512        # per side, drawn uniformly from the agent batch and from the demos
gradient_penalty_coeff: 0.0
discriminator_entropy_coeff: 0.0
# learned reward (LearnedReward arguments)
reward_form: gail        # gail: -log(1-D) > 0 | log_d: log D < 0
reward_normalize: standard   # none | standard | scale
reward_clip: null
allow_variable_horizon: false  # see torchrl_irl.trainers.adversarial (survival bias under terminations)
absorbing_state: true          # with allow_variable_horizon: price the steps after a termination (torchrl_irl.rewards.absorbing)
# evaluation (deterministic policy, true env reward, expert-normalised score)
eval_interval: 20480
eval_episodes: 5
final_eval_episodes: 10
video: false             # a rendered deterministic episode in TensorBoard (MuJoCo ids; headless: apt-get install libosmesa6)
video_max_steps: null      # null: 200 steps
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 20480
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
progress: true
