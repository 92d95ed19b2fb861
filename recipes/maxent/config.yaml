# Tabular IRL on grid worlds, exact dynamic programming (no sampling).
#   python recipes/maxent/train.py                                   # Deep MaxEnt, 32x32 objectworld, 64 demos
#   python recipes/maxent/train.py algo=linear features=discrete      # MaxEnt IRL (Ziebart et al. 2008)
#   python recipes/maxent/train.py algo=causal env=gridworld grid_size=8 features=onehot
#   python recipes/maxent/train.py algo=apprenticeship features=discrete num_iterations=30
#   python recipes/maxent/train.py env=binaryworld algo=deep num_demos=128
env: objectworld          # the world: objectworld | gridworld | binaryworld
algo: deep                # linear (Ziebart 2008) | causal (Ziebart 2010) | deep (Wulfmeier 2016) | apprenticeship (Abbeel & Ng 2004)
seed: 0
device: cpu               # cpu | cuda | cuda:N | auto: the tabular DP (and Deep MaxEnt's network) on the device
num_threads: 1            # the DP is many small ops: one thread is fastest on shared cores
dtype: float64            # float64 | float32
# world
grid_size: 32
horizon: 50               # decisions per trajectory
discount: 1.0
wind: 0.3                 # probability of a random action (Levine et al. 2011)
features: continuous      # objectworld: continuous | discrete; gridworld: onehot | coordinates; binaryworld: ignored
num_objects: null         # objectworld: default grid_size^2 / 16
num_colours: 2
# demonstrations
num_demos: 64
expert: optimal           # optimal (value iteration, as in Levine et al. 2011) | soft (soft-optimal, the MaxEnt model)
# optimisation (natural budget: gradient iterations, one backward + forward pass each)
num_iterations: 200
lr: 0.05                  # linear / causal (Adam)
deep_lr: 0.01             # deep (Adam)
weight_decay: 1.0e-4      # deep: L2 on the network weights
reward_l2: 0.01           # deep: L2 on the reward table, keeps the reward bounded with few demos
hidden_sizes: [32, 32]    # deep
deep_variant: causal      # backward pass of Deep MaxEnt: causal | maxent
start: demos              # condition on the demos' start states (demos) or use the MDP's p0 (mdp)
epsilon: 1.0e-3           # apprenticeship: stop when the margin t <= epsilon
# evaluation and logging
eval_interval: 25         # EVD every k iterations
progress: true            # tqdm bar
# recipe conventions
log_dir: runs
run_name: null
checkpoint_dir: null
checkpoint_interval: 50
resume: false
overwrite: false         # resume=false into a run directory holding a run: move it aside (never deleted)
resume_override: []      # keys allowed to differ from the checkpoint's config on resume (recorded)
