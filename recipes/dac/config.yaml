# DAC (Kostrikov et al. 2019, arXiv:1809.02925): GAIL's (or AIRL's) discriminator with an off-policy learner on a
# replay: TorchRL's SACLoss on continuous actions, soft Q-learning on discrete ones.
# python recipes/dac/train.py                                   # Pendulum-v1, 12k env steps
# python recipes/dac/train.py env=InvertedPendulum-v5           # terminations: absorbing states
# python recipes/dac/train.py env=CartPole-v1                   # discrete actions: soft Q-learning
# python recipes/dac/train.py env=dm_control/cartpole-swingup   # collector=auto: TorchRL's Collector
# python recipes/dac/train.py discriminator=airl state_only=true # AIRL's D; its reward g(s) transfers
# python recipes/dac/train.py env=HalfCheetah-v5 num_demos=4 total_frames=300000 buffer_size=300000 eval_interval=10000
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
data:  # Expert demonstrations: the shipped expert's, or your own (TED memmap).
  num_demos: 4  # first N episodes of the demo set
  subsample_every: 1  # keep every k-th transition of each episode (the GAIL paper: 20)
  demo_root: null  # directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)
  demo_path: null  # your own demo directory (docs: your own demonstrations); overrides the root
collector:  # The collector (lean for gymnasium ids, TorchRL's for dm-control); uniform random actions at first.
  kind: auto  # [collector] auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector | torchrl
  num_envs: 1  # envs stepped side by side (a batch is summed over them)
  frames_per_batch: 50  # frames collected between update rounds (summed over num_envs)
  total_frames: 12000  # env steps of the whole run
  init_random_frames: 1000  # frames of uniform random actions before the learned policy collects
sac:  # The learner on a replay of agent transitions (no reward stored): TorchRL's SACLoss + SoftUpdate on continuous
  utd_ratio: 1.0  # learner steps per collected frame after the warm-up
  buffer_size: 100000  # agent replay capacity (checkpoints store the filled rows only)
  batch_size: 256  # rows per learner step, drawn from the replay
  hidden_sizes: [256,256]  # actor and twin-Q MLP widths (discrete: the Q-network's)
  activation: relu  # SAC: actor hidden activation
  gamma: 0.99  # discount
  tau: 0.005  # target networks' soft-update rate
  lr: 0.0003  # Adam step size of actor, twin Q and temperature (discrete: of the Q-network)
  alpha_init: 1.0  # SAC: initial entropy temperature (learned to TorchRL's target entropy)
  sac_fast_path: true  # SAC: the same SACLoss objective on plain tensors (tests/trainers check it)
  soft_q_alpha: 0.01  # soft Q-learning (discrete actions): the fixed temperature of softmax(Q/alpha)
reward_model:  # The discriminator (agent side from the replay, expert side from the demos) and the reward it gives the
  kind: gail  # [discriminator] gail: GAILDiscriminatorLoss (the DAC paper) | airl: D = exp f / (exp f + pi), the learner trained on f
  inputs: state_action  # [discriminator_inputs] gail: what D reads
  hidden_sizes: [64,64]  # [discriminator_hidden_sizes] gail: MLP widths
  state_only: false  # airl: g(s) instead of g(s, a) (the disentangled reward that transfers)
  g_hidden_sizes: [64,64]  # airl: f = g(s[,a]) + gamma h(s') - h(s), shaping discount gamma
  h_hidden_sizes: [64,64]  # airl: the potential h
  action_bound_eps: 1e-06  # airl: expert actions on a tanh bound are clamped this close for log pi
  lr: 0.0003  # [discriminator_lr] Adam step size
  every: 1  # [discriminator_every] one discriminator step every k learner steps
  batch_size: 256  # [discriminator_batch_size] rows per side per step
  gradient_penalty_coeff: 10.0  # gradient penalty on real states (absorbing rows left out)
  entropy_coeff: 0.0  # [discriminator_entropy_coeff] Bernoulli-entropy bonus
  reward_form: logit  # gail only: logit: log D - log(1-D) (DAC) | gail: -log(1-D) > 0 | log_d: log D < 0
  absorbing_state: true  # a terminated transition goes to an absorbing state, its own replay entry
  allow_variable_horizon: false  # without absorbing_state: accept terminations (survival bias)
eval:  # Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner).
  interval: 2000  # [eval_interval] env steps (or updates) between evaluations
  episodes: 5  # [eval_episodes] episodes per evaluation
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
stop:  # Ending the run before its budget.
  at_score: null  # [stop_at_score] stop once stop_patience evaluations in a row reach it
  patience: 2  # [stop_patience] consecutive evaluations at or above stop_at_score
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 2000  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
