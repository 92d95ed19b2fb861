"""The config groups every recipe shares: ``env``, ``data``, ``collector``, ``policy``, ``ppo``, ``trpo``, ``eval``, ``run``.

A recipe composes these (with its own defaults through :func:`~torchrl_irl.config.group`) and adds the groups
only it has (``reward_model`` for a discriminator or a cost, ``sac``, ``dagger``, ...). One concept has one name
everywhere: ``collector`` is how batches are collected, ``eval_episodes`` how many evaluation episodes, and so on.
The library's builders take these typed groups (``make_collector(cfg.collector, cfg.env, ...)``), never a raw
recipe config.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from torchrl_irl.config.core import option

__all__ = [
    "CollectorConfig",
    "DataConfig",
    "EnvConfig",
    "EvalConfig",
    "PPOConfig",
    "PolicyConfig",
    "RunConfig",
    "TRPOConfig",
]

CollectorKind = Literal["auto", "lean", "torchrl", "multisync", "ray", "async"]


@dataclass
class EnvConfig:
    """The task (a gymnasium id or dm_control/<domain>-<task>) and the run's seed."""

    id: str = option("Pendulum-v1", "gymnasium id or dm_control/<domain>-<task>", alias="env")
    seed: int = option(0, "seeds the envs, the networks and every sampler of the run")


@dataclass
class DataConfig:
    """Expert demonstrations: the shipped expert's, or your own (TED memmap)."""

    num_demos: int = option(10, "first N episodes of the demo set")
    subsample_every: int = option(1, "keep every k-th transition of each episode (the GAIL paper: 20)")
    demo_root: str | None = option(None, "directory of experts (null: $TORCHRL_IRL_ASSETS, else the shipped ones)")
    demo_path: str | None = option(None, "your own demo directory (docs: your own demonstrations); overrides the root")


@dataclass
class CollectorConfig:
    """How the agent's batches are collected (torchrl_irl.collectors.make_collector)."""

    kind: CollectorKind = option(
        "auto",
        "auto: lean for gymnasium ids, torchrl otherwise | lean: GymVectorCollector (exact resume) | torchrl | "
        "multisync: num_workers processes | ray: Ray actors on 127.0.0.1 unless ray_address | async: one stale batch",
        alias="collector",
    )
    num_envs: int = option(8, "envs stepped side by side (a batch is summed over them)")
    num_workers: int | None = option(None, "multisync / ray: worker processes (null: 1)")
    ray_address: str | None = option(None, "ray: an existing cluster (host:port); null starts one on 127.0.0.1")
    frames_per_batch: int = option(2048, "env steps per batch, summed over num_envs")
    total_frames: int = option(122880, "env steps of the whole run")


@dataclass
class PolicyConfig:
    """The tanh-Gaussian (or categorical) policy, its value function, and the advantage estimate (TorchRL GAE)."""

    optimizer: Literal["trpo", "ppo"] = option(
        "trpo", "trpo: torchrl_irl TRPOLoss (as the GAIL paper) | ppo: TorchRL ClipPPOLoss", alias="policy_optimizer"
    )
    hidden_sizes: list[int] = option([64, 64], "policy and value MLP widths")
    activation: Literal["tanh", "relu"] = option("tanh", "hidden activation")
    init_log_std: float = option(0.0, "initial state-independent log-std of the Gaussian")
    gamma: float = option(0.95, "discount")
    gae_lambda: float = option(0.95, "GAE lambda (bootstraps on truncation, not on termination)")
    normalize_advantage: bool = option(True, "standardise advantages per batch")
    loss_critic_type: Literal["l2", "l1", "smooth_l1"] = option("l2", "value loss")
    entropy_coeff: float = option(0.0, "policy entropy bonus c_H * H(pi), >= 0 (0: off)")


@dataclass
class PPOConfig:
    """TorchRL's ClipPPOLoss and its minibatch loop (policy_optimizer=ppo)."""

    lr: float = option(3.0e-4, "Adam step size of actor and critic")
    clip_epsilon: float = option(0.2, "ratio clip")
    critic_coeff: float = option(0.5, "weight of the value loss")
    ppo_epochs: int = option(10, "passes over each batch")
    minibatch_size: int = option(64, "rows per gradient step")
    max_grad_norm: float = option(0.5, "gradient-norm clip (0: off)")
    ppo_fast_path: bool = option(True, "the same ClipPPOLoss objective on plain tensors (tested equal)")
    ppo_compile: bool = option(False, "torch.compile the fast path (one-off compilation)")


@dataclass
class TRPOConfig:
    """torchrl_irl's TRPOLoss and the value fit after each step (policy_optimizer=trpo)."""

    max_kl: float = option(0.02, "trust-region radius (mean KL)")
    damping: float = option(0.1, "Fisher damping")
    cg_iters: int = option(10, "conjugate-gradient iterations")
    backtrack_iters: int = option(10, "line-search steps")
    backtrack_coeff: float = option(0.8, "line-search shrink factor")
    critic_lr: float = option(1.0e-3, "Adam step size of the value fit")
    critic_epochs: int = option(5, "value-fit passes per batch")
    critic_minibatch_size: int = option(64, "value-fit rows per step")


@dataclass
class EvalConfig:
    """Deterministic evaluation on the env's true reward, normalised to the expert (never fed to a learner)."""

    interval: int = option(20480, "env steps (or updates) between evaluations", alias="eval_interval")
    episodes: int = option(5, "episodes per evaluation", alias="eval_episodes")
    final_episodes: int = option(10, "episodes of the final evaluation", alias="final_eval_episodes")


@dataclass
class RunConfig:
    """Where the run writes (TensorBoard, checkpoints, summary.json), resume, and the process settings."""

    device: str = option("cpu", "the learner's device (cpu, cuda, cuda:1, mps); envs step on the CPU")
    num_threads: int = option(1, "torch threads (1 is fastest for these sizes on this kind of CPU)")
    log_dir: str = option("runs", "root of run directories")
    run_name: str | None = option(None, "one path component (null: <algo>_<env>_seed<seed>)")
    checkpoint_dir: str | None = option(None, "null: <run>/checkpoints")
    checkpoint_interval: int = option(20480, "steps between checkpoints")
    resume: bool = option(False, "continue from the newest intact checkpoint")
    overwrite: bool = option(False, "resume=false into a directory holding a run: move it aside (never deleted)")
    resume_override: list[str] = option([], "keys allowed to differ from the checkpoint's config (recorded)")
    progress: bool = option(True, "tqdm progress bar (evaluations are logged either way)")
