# DAgger (Ross, Gordon & Bagnell 2011, arXiv:1011.0686) with a shipped expert as the interactive teacher.
#   python recipes/dagger/train.py                                  # Pendulum-v1 from 1 demo, 5 rounds
#   python recipes/dagger/train.py env=HalfCheetah-v5 num_demos=4 frames_per_round=5000
#   python recipes/dagger/train.py env=PointMassNav-v0 num_demos=3  # command-conditioned task, branched policy
env: Pendulum-v1
seed: 0
device: cpu
num_threads: 1
num_demos: 1               # initial expert episodes D_0 (round 0 = BC on them)
demo_root: null            # directory of experts (default: assets/experts)
demo_path: null          # your own demo directory (README "Your own demonstrations"); overrides the shipped demos
# DAgger
num_rounds: 5              # rounds after the initial fit
frames_per_round: 1000     # env steps sampled with π_i and labelled by the expert, per round
total_frames: null         # if set: num_rounds = total_frames / frames_per_round
frames_per_batch: null     # collector batch (one expert call per batch); null: one batch per round
num_envs: 1                # vectorised envs (PointMassNav-v0 only; gymnasium envs: 1)
collector: null            # null: TorchRL's Collector in this process (as before); multisync: TorchRL MultiSyncCollector
num_workers: null          # multisync: worker processes (gymnasium ids: one env each; PointMassNav-v0: num_envs split)
beta_schedule: expert_first  # constant | linear | exponential | expert_first
beta: null                 # constant: β
beta_start: null           # linear: β_1 (default 1)
beta_end: null             # linear: β_num_rounds (default 0)
beta_p: null               # exponential: β_i = p^(i-1)
warm_start: true           # continue from the last round's weights (false: re-initialise each round)
selection: return          # validation criterion for the returned policy: return | agreement
agreement_tol: 0.05        # continuous actions agree within this fraction of the action range
# BC after each aggregation (natural budget: gradient steps)
num_steps_initial: 2000
num_steps_per_round: 1000
batch_size: 256
lr: 1.0e-3
loss_type: auto            # auto (continuous: mse on the deterministic action; discrete: cross_entropy) | nll | cross_entropy | mse
entropy_coeff: 1.0e-3
l2_coeff: 0.0
policy: auto               # auto (branched if the env has a command) | mlp | branched
hidden_sizes: [256, 256]
head_sizes: [64]           # branched policy: hidden sizes of each command's head
normalize_obs: true        # frozen statistics from the initial demos, shared by env, demos and rounds
# validation (every round, same start states) and final evaluation (other seeds)
val_episodes: 5
final_eval_episodes: 10
max_episode_steps: 1000    # rollouts stop here if the env has no time limit of its own
eval_bc_baseline: true     # also evaluate the round-0 policy (BC on the same demos) on the final seeds
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 1     # rounds between checkpoints
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
