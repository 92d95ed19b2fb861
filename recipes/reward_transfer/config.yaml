# A fresh policy trained on a learned reward alone, evaluated on the true reward of the (possibly changed) env.
# python recipes/airl/train.py state_only=true log_dir=runs/src
# python recipes/reward_transfer/train.py reward_from=runs/src/airl_Pendulum-v1_seed0 reward_form=g
# python recipes/reward_transfer/train.py reward_from=runs/src/airl_Pendulum-v1_seed0 reward_form=g         dynamics=m=2.0 entropy_alpha=0.1
# Generated from the recipe's config dataclass; edit that, then: python -m torchrl_irl.config
env:  # The task, its physics (as registered, or changed) and the run's seed.
  id: Pendulum-v1  # [env] gymnasium id or dm_control/<domain>-<task>
  seed: 0  # seeds the envs, the networks and every sampler of the run
  dynamics: ''  # changed physics (torchrl_irl.envs.parse_dynamics), e.g. m=2.0 or mass:torso=1.5,gear:bfoot=0; '': as registered
collector:  # How the agent's batches are collected (torchrl_irl.collectors.make_collector).
  kind: auto  # [collector] auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector (exact resume) | torchrl | multisync: num_workers processes | ray: Ray actors on 127.0.0.1 unless ray_address | async: one stale batch
  num_envs: 8  # envs stepped side by side (a batch is summed over them)
  num_workers: null  # multisync / ray: worker processes (null: 1)
  ray_address: null  # ray: an existing cluster (host:port); null starts one on 127.0.0.1
  frames_per_batch: 2048  # env steps per batch, summed over num_envs
  total_frames: 368640  # env steps of the whole run
policy:  # The tanh-Gaussian (or categorical) policy, its value function, and the advantage estimate (TorchRL GAE).
  optimizer: trpo  # [policy_optimizer] trpo: torchrl_irl TRPOLoss (as the GAIL paper) | ppo: TorchRL ClipPPOLoss
  hidden_sizes: [64,64]  # policy and value MLP widths
  activation: tanh  # hidden activation
  init_log_std: 0.0  # initial state-independent log-std of the Gaussian
  gamma: 0.95  # discount
  gae_lambda: 0.95  # GAE lambda (bootstraps on truncation, not on termination)
  normalize_advantage: true  # standardise advantages per batch
  loss_critic_type: l2  # value loss
  entropy_coeff: 0.0  # policy entropy bonus c_H * H(pi), >= 0 (0: off)
trpo:  # torchrl_irl's TRPOLoss and the value fit after each step (policy_optimizer=trpo).
  max_kl: 0.02  # trust-region radius (mean KL)
  damping: 0.1  # Fisher damping
  cg_iters: 10  # conjugate-gradient iterations
  backtrack_iters: 10  # line-search steps
  backtrack_coeff: 0.8  # line-search shrink factor
  critic_lr: 0.001  # Adam step size of the value fit
  critic_epochs: 5  # value-fit passes per batch
  critic_minibatch_size: 64  # value-fit rows per step
ppo:  # TorchRL's ClipPPOLoss and its minibatch loop (policy_optimizer=ppo).
  lr: 0.0003  # Adam step size of actor and critic
  clip_epsilon: 0.2  # ratio clip
  critic_coeff: 0.5  # weight of the value loss
  ppo_epochs: 10  # passes over each batch
  minibatch_size: 64  # rows per gradient step
  max_grad_norm: 0.5  # gradient-norm clip (0: off)
  ppo_fast_path: true  # the same ClipPPOLoss objective on plain tensors (tested equal)
  ppo_compile: false  # torch.compile the fast path (one-off compilation)
reward:  # The learned reward (required; never the env's) and MaxEnt RL on it.
  reward_from: null  # a run directory of recipes/{gail,airl,dac,gcl,iq_learn}/train.py (or its reward/)
  reward_form: null  # null: the form it was trained with | AIRL: airl (f - log pi of the new policy), g (transferable), f
  reward_normalize: artefact  # artefact: the mode it was trained with | none | standard | scale
  entropy_alpha: 0.0  # MaxEnt RL: train on r - alpha * log pi(a|s) (0: plain RL; form airl already holds alpha 1)
eval:  # Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner).
  interval: 40960  # [eval_interval] env steps (or updates) between evaluations
  episodes: 5  # [eval_episodes] episodes per evaluation
  final_episodes: 10  # [final_eval_episodes] episodes of the final evaluation
run:  # Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings.
  device: cpu  # the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU
  num_threads: 1  # torch threads (1 is fastest for these sizes on this kind of CPU)
  log_dir: runs  # root of run directories
  run_name: null  # one path component (null: <algo>_<env>_seed<seed>)
  checkpoint_dir: null  # null: <run>/checkpoints
  checkpoint_interval: 40960  # steps between checkpoints
  resume: false  # continue from the newest intact checkpoint
  overwrite: false  # resume=false into a directory holding a run: move it aside (never deleted)
  resume_override: []  # keys allowed to differ from the checkpoint's config (recorded)
  progress: true  # tqdm progress bar (evaluations are logged either way)
