# DAC: off-policy adversarial imitation (Kostrikov et al. 2019) -- GAIL's (or AIRL's) discriminator + TorchRL's SACLoss.
#   python recipes/dac/train.py                                   # Pendulum-v1, 12k env steps
#   python recipes/dac/train.py env=InvertedPendulum-v5           # terminations: absorbing states
#   python recipes/dac/train.py discriminator=airl state_only=true # AIRL's discriminator; its reward transfers
#   python recipes/dac/train.py env=HalfCheetah-v5 num_demos=4 total_frames=300000 buffer_size=300000 eval_interval=10000
env: Pendulum-v1
seed: 0
device: cpu
num_threads: 1
num_demos: 4             # first N shipped episodes
subsample_every: 1       # keep every k-th transition of each episode
demo_root: null          # directory of experts (default: assets/experts)
demo_path: null          # your own demo directory (README "Your own demonstrations"); overrides the shipped demos
total_frames: 12000
# collection: the lean gymnasium collector, uniform random actions for the first init_random_frames frames
num_envs: 1
frames_per_batch: 50     # frames collected between update rounds (summed over num_envs)
init_random_frames: 1000
# SAC (torchrl SACLoss + SoftUpdate; replay of agent transitions)
utd_ratio: 1.0           # SAC steps per collected frame after the warm-up
buffer_size: 100000      # replay capacity (checkpoints store the whole capacity: keep it near total_frames)
batch_size: 256          # SAC batch, drawn uniformly from the replay
hidden_sizes: [256, 256]
activation: relu         # relu | tanh
gamma: 0.99
tau: 0.005
lr: 3.0e-4
alpha_init: 1.0
sac_fast_path: true      # SACLoss+Adam+SoftUpdate written out on plain tensors (tested equal); false: TorchRL's
# discriminator: agent side from the replay, expert side from the demos
#   gail: GAILDiscriminatorLoss (the DAC paper); airl: AIRLDiscriminatorLoss, D = exp f / (exp f + pi(a|s)), log pi of
#   the live policy recomputed for every sampled batch (both sides); SAC's reward is then f (SAC adds -alpha log pi)
discriminator: gail      # gail | airl
discriminator_inputs: state_action   # gail: state_action | state | state_next_state
discriminator_hidden_sizes: [64, 64] # gail
state_only: false        # airl: g(s) instead of g(s, a) (the disentangled reward that transfers)
g_hidden_sizes: [64, 64] # airl: f = g(s[,a]) + gamma h(s') - h(s), the shaping discount is gamma
h_hidden_sizes: [64, 64]
action_bound_eps: 1.0e-6 # airl: expert actions on a tanh bound are clamped this close for log pi
discriminator_lr: 3.0e-4
discriminator_every: 1               # one discriminator step every k SAC steps
discriminator_batch_size: 256        # per side
gradient_penalty_coeff: 10.0
discriminator_entropy_coeff: 0.0
# learned reward, recomputed from the live discriminator for every sampled SAC batch
reward_form: logit       # gail only: logit: log D - log(1-D) (DAC) | gail: -log(1-D) > 0 | log_d: log D < 0
absorbing_state: true    # a terminated transition goes to an absorbing state, stored as its own replay entry
allow_variable_horizon: false  # without absorbing_state: accept terminations (survival bias, see trainers/adversarial)
# evaluation (deterministic policy, true env reward, expert-normalised score)
eval_interval: 2000
eval_episodes: 5
final_eval_episodes: 10
stop_at_score: null      # end the run early once stop_patience evaluations in a row reach this normalised score
stop_patience: 2
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 2000
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
progress: true
