# IQ-Learn (inverse soft-Q learning, Garg et al. 2021, arXiv:2106.12142) from the shipped expert demonstrations.
# python recipes/iq_learn/train.py env=CartPole-v1 num_demos=1  # offline, 3000 gradient steps
# python recipes/iq_learn/train.py env=Pendulum-v1 num_demos=10 online=true value_loss=value regularizer=all alpha=0.05 num_steps=5000
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: CartPole-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # Expert demonstrations: the shipped expert's, or your own (TED memmap).
  num_demos: 1  # first N episodes of the demo set
  subsample_every: 1  # keep every k-th transition of each episode (the GAIL paper: 20)
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
iq:  # The IQ-Learn objective (torchrl_irl.objectives.IQLearnLoss) and its optimiser.
  online: false  # false: demonstrations only | true: plus an agent replay (TorchRL Collector)
  num_steps: 3000  # offline: gradient steps; online: env frames of the whole run
  batch_size: 256  # expert rows per gradient step (online: as many agent rows)
  gamma: 0.99  # discount
  alpha: 0.01  # entropy temperature (soft-Q policy softmax(Q/alpha); SAC-style actor)
  value_loss: value_expert  # value: expert + agent states (online) | value_expert, v0: expert states only (offline)
  regularizer: expert  # rows of the chi2 term (all: expert + agent)
  regularizer_alpha: 0.5  # chi2 weight: the term is r_Q^2 / (4 regularizer_alpha)
  use_target_network: true  # V(s') from a soft-updated target Q-network
  bc_coef: 0.0  # continuous: weight of -log pi(a_E|s) on expert rows in the actor loss (0: none)
  tau: 0.005  # target update rate
  critic_lr: 0.0003  # Adam step size of the Q-network
  actor_lr: 0.0003  # Adam step size of the SAC-style actor (continuous actions)
  hidden_sizes: [64,64]  # Q-network and actor MLP widths
  fast_path: true  # continuous: the same IQLearnLoss step on plain tensors (tests/trainers check it equal)
  log_interval: 100  # offline: gradient steps between logs (checkpoints fall on these)
agent:  # The agent's side (online=true only): TorchRL Collector and replay.
  frames_per_batch: 200  # env steps per collected batch
  init_random_frames: 1000  # frames collected before the first gradient step
  utd_ratio: 1.0  # gradient steps per collected frame
  buffer_size: 100000  # agent replay capacity
eval:  # Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner).
  interval: 1000  # [eval_interval] env steps (or updates) between evaluations
  episodes: 5  # [eval_episodes] episodes per evaluation
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 1000  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
