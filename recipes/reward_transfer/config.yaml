# A fresh policy trained on a learned reward ALONE (exported by a GAIL / AIRL / GCL run), evaluated on the true
# reward of the env -- the same env, or one with changed dynamics (AIRL, Fu et al. 2018, the transfer experiments).
#   python recipes/airl/train.py state_only=true log_dir=runs/src
#   python recipes/reward_transfer/train.py reward_from=runs/src/airl_Pendulum-v1_seed0 reward_form=g dynamics=m=2.0
env: Pendulum-v1         # the env the reward was learned on (checked against the artefact)
dynamics: ""             # changed physics (torchrl_irl.envs.parse_dynamics), e.g. m=2.0, or mass:torso=1.5,gear:bfoot=0
seed: 0
device: cpu
num_threads: 1
total_frames: 368640
frames_per_batch: 2048     # per policy step, summed over num_envs
collector: auto          # auto | lean | torchrl
num_envs: 8
# the learned reward (required): LearnedReward.from_run(reward_from, form=reward_form); never the env's reward
reward_from: null        # a run directory of recipes/{gail,airl,dac,gcl}/train.py (or its reward/ directory)
reward_form: null        # null: the trained form; AIRL: airl (f - log pi of the new policy) | g (transferable) | f; GAIL: gail | log_d
reward_normalize: artefact  # artefact (the trained mode) | none | standard | scale
# MaxEnt RL on the learned reward: train on r - entropy_alpha * log pi(a|s) (the soft reward of AIRL's transfer
# experiments); 0 = plain RL. Form airl already holds -log pi (alpha 1) and refuses a positive value.
entropy_alpha: 0.0
# policy optimiser and networks (64x64 tanh MLPs, tanh-Gaussian policy, state-independent log-std)
policy_optimizer: trpo   # trpo (torchrl_irl TRPOLoss) | ppo (torchrl ClipPPOLoss)
hidden_sizes: [64, 64]
activation: tanh         # tanh | relu
init_log_std: 0.0
# advantages: torchrl.objectives.value.GAE (bootstraps on truncation, not on termination); AIRL's Pendulum settings
gamma: 0.95
gae_lambda: 0.95
normalize_advantage: true
loss_critic_type: l2     # l2 | l1 | smooth_l1
# TRPO (TRPOLoss arguments + the value fit)
max_kl: 0.02
damping: 0.1
cg_iters: 10
backtrack_iters: 10
backtrack_coeff: 0.8
entropy_coeff: 0.0       # TRPO/PPO surrogate entropy bonus (a regulariser of the step, not MaxEnt RL; see entropy_alpha)
critic_lr: 1.0e-3
critic_epochs: 5
critic_minibatch_size: 64
# PPO (ClipPPOLoss arguments + the minibatch loop)
lr: 3.0e-4
clip_epsilon: 0.2
critic_coeff: 0.5
ppo_epochs: 10
minibatch_size: 64
max_grad_norm: 0.5
ppo_fast_path: true
# evaluation (deterministic policy, TRUE reward of the env with its dynamics)
eval_interval: 40960
eval_episodes: 5
final_eval_episodes: 10
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 40960
resume: false
progress: true
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
