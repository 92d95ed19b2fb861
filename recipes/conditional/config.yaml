# Command-conditioned imitation (Codevilla et al. 2018, arXiv:1710.02410) on the point-mass navigation task:
# BC on scripted-expert demos labelled with a command (go to goal A, B or C).
#   python recipes/conditional/train.py                          # branched policy
#   python recipes/conditional/train.py policy=unconditioned     # cannot follow commands
#   python recipes/conditional/train.py policy=command_input
env: PointMassNav-v0
seed: 0
device: cpu
num_threads: 1
num_demos: 60              # expert episodes, commands balanced (A, B, C, A, ...)
policy: branched           # branched | command_input | unconditioned
hidden_sizes: [64, 64]     # trunk (branched) or whole MLP
head_sizes: [32]           # hidden sizes of each command's head (branched)
# task
horizon: 50
goal_radius: 0.2
noise_std: 0.05
# optimisation (natural budget: gradient steps)
num_steps: 1500
batch_size: 128
lr: 3.0e-3
loss_type: mse             # mse | nll | auto. mse: validation selects on action error (a tanh-Gaussian NLL rewards
                           # shrinking scales and picked under-trained checkpoints here)
entropy_coeff: 1.0e-3
l2_coeff: 0.0
val_fraction: 0.2          # fraction of episodes held out for best-on-validation selection
val_interval: 250
select_metric: auto       # auto (action_mse for continuous, loss_bc for discrete) | loss_bc | action_mse
# evaluation: success rate per command
eval_interval: 500
eval_episodes: 20          # per command, during training
final_eval_episodes: 100   # per command, final (other start states)
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 500
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
