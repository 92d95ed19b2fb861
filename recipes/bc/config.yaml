# Behavioural cloning on shipped expert demonstrations.
#   python recipes/bc/train.py                     # HalfCheetah-v5, 25 demos
#   python recipes/bc/train.py env=Hopper-v5 num_demos=4 seed=1
env: HalfCheetah-v5
seed: 0
device: cpu
num_threads: 1
num_demos: 25            # first N shipped episodes
subsample_every: 1       # keep every k-th transition of each episode (the GAIL paper: 20)
demo_root: null          # directory of experts (default: assets/experts)
demo_path: null          # your own demo directory (README "Your own demonstrations"); overrides the shipped demos
# optimisation (natural budget: gradient steps)
num_steps: 10000
batch_size: 256
lr: 1.0e-3
loss_type: auto          # auto | nll | cross_entropy | mse
entropy_coeff: 1.0e-3
l2_coeff: 0.0
hidden_sizes: [256, 256]
normalize_obs: true      # frozen statistics from the training demos, shared by env and demos
val_fraction: 0.2        # fraction of episodes held out for best-on-validation selection
val_interval: 500
select_metric: auto       # auto (action_mse for continuous, loss_bc for discrete) | loss_bc | action_mse
# evaluation
eval_interval: 2500
eval_episodes: 5
final_eval_episodes: 10
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 2500
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
