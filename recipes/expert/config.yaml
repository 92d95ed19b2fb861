# Train an expert with TorchRL and write <export root>/<env-id>/ (weights, demos, metadata); the root is
# the one the recipes read (demo_root=null): $TORCHRL_IRL_ASSETS, else the package's assets/experts.
# python recipes/expert/train.py env=HalfCheetah-v5 total_frames=100000
env: Pendulum-v1
seed: 0
algo: auto              # auto: sac for continuous actions, ppo for discrete
total_frames: 20000
device: cpu
num_threads: 1
# SAC
init_random_frames: 5000
frames_per_batch: 1000
utd_ratio: 1.0
batch_size: 256
buffer_size: 300000        # checkpoints store the whole capacity: keep it near the frame budget
lr: 3.0e-4
gamma: 0.99
tau: 0.005
hidden_sizes: [256, 256]
sac_fast_path: true        # SACLoss+Adam+SoftUpdate written out on plain tensors (tested equal); false: TorchRL's
# PPO (discrete)
ppo_frames_per_batch: 2048
ppo_epochs: 10
ppo_minibatch_size: 64
ppo_lr: 3.0e-4
ppo_entropy_coeff: 0.0
gae_lambda: 0.95
clip_epsilon: 0.2
# evaluation / export
eval_interval: 10000
eval_episodes: 10
num_demo_episodes: 25
export_dir: null          # null: where every recipe looks ($TORCHRL_IRL_ASSETS, else the package's assets/experts)
export: true
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 10000
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
