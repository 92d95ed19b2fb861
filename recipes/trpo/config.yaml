# TRPO (Schulman et al. 2015) on the env's true reward.
# python recipes/trpo/train.py env=HalfCheetah-v5 total_frames=1000000
env: HalfCheetah-v5
dynamics: ""             # changed physics (torchrl_irl.envs.parse_dynamics), e.g. m=2.0 for Pendulum-v1; "" = as registered
seed: 0
device: cpu
num_threads: 1
total_frames: 1000000
frames_per_batch: 2048     # per TRPO step, summed over num_envs
# collection: auto = lean for gymnasium ids, torchrl for dm_control/... and others;
#   lean = GymVectorCollector (gymnasium ids, exact resume); torchrl = TorchRL Collector (any env);
#   multisync = TorchRL MultiSyncCollector, num_workers processes; ray = TorchRL RayCollector, num_workers Ray actors
#   (pip install -e ".[ray]"; local on 127.0.0.1 unless ray_address); async = TorchRL MultiAsyncCollector, one worker
#   collecting during the update (batches one update stale). All but lean restart episodes on resume.
collector: auto          # auto | lean | torchrl | multisync | ray | async
num_envs: 4
num_workers: null         # multisync / ray: worker processes, each steps num_envs // num_workers envs (null: 1)
ray_address: null         # ray: an existing cluster ("<head-ip>:6379"); null starts a local instance on 127.0.0.1
# networks: 64x64 tanh MLPs, tanh-Gaussian policy with a state-independent log-std
hidden_sizes: [64, 64]
activation: tanh         # tanh | relu
init_log_std: -0.5      # as Spinning Up; the tanh-Gaussian starts less noisy
# reward: the env's (default) or one exported by an IRL run (LearnedReward.from_run; README "A learned reward")
reward_from: null        # a run directory of recipes/{gail,airl,gcl}/train.py
reward_form: null        # null: the trained form; AIRL: airl (f - log pi of the new policy) | g (transferable) | f
# advantages: torchrl.objectives.value.GAE (bootstraps on truncation, not on termination)
gamma: 0.99
gae_lambda: 0.97
# TRPOLoss keyword arguments (same names and defaults as the constructor, except max_kl)
max_kl: 0.02
damping: 0.1
cg_iters: 10
cg_residual_tol: 1.0e-10
backtrack_iters: 10
backtrack_coeff: 0.8
entropy_coeff: 0.0
normalize_advantage: true
loss_critic_type: l2     # l2 | l1 | smooth_l1
# value function, fitted with Adam after each TRPO step
critic_lr: 1.0e-3
critic_epochs: 5
critic_minibatch_size: 64
# evaluation (deterministic policy, true env reward)
eval_interval: 50000
eval_episodes: 3
final_eval_episodes: 10
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 50000
resume: false
progress: true
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
