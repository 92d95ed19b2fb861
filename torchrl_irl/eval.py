"""Deterministic evaluation and expert-normalised scores."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from torchrl_irl.devices import module_device, to_device
from torchrl_irl.envs import NORM_KEY, episode_seed, make_env, parse_env_id

logger = logging.getLogger(__name__)

__all__ = [
    "RAW_RETURN_NOTE",
    "BatchedEvaluator",
    "EvalResult",
    "configure_headless_rendering",
    "evaluate",
    "evaluate_batched",
    "gif_summary",
    "normalized_score",
    "render_episode",
    "score_from_metadata",
]


@dataclass
class EvalResult:
    mean_return: float
    std_return: float
    returns: list[float]
    lengths: list[int]

    def as_dict(self) -> dict:
        return asdict(self)


def normalized_score(ret: float, expert_return: float, random_return: float) -> float:
    """Expert-normalised score ``(R - R_random) / (R_expert - R_random)``: 0 is random, 1 is the expert."""
    denom = expert_return - random_return
    if denom <= 0:
        raise ValueError(
            f"expert_return ({expert_return}) must exceed random_return ({random_return}) to normalise a score."
        )
    return (ret - random_return) / denom


RAW_RETURN_NOTE = (
    "no expert/random returns for these demonstrations (no metadata.json in demo_path): the score is the raw "
    "env return (final_eval_return); an expert-normalised score needs expert_return_mean and random_return_mean"
)


def score_from_metadata(ret: float, meta: dict | None) -> float | None:
    """The expert-normalised score of ``ret`` from demo metadata, or ``None`` without metadata (a user's own demos
    without ``metadata.json``: report the raw return, see :data:`RAW_RETURN_NOTE`)."""
    if meta is None:
        return None
    return normalized_score(ret, meta["expert_return_mean"], meta["random_return_mean"])


@torch.no_grad()
def evaluate(
    policy: Callable[[TensorDictBase], TensorDictBase] | None,
    env: EnvBase,
    *,
    num_episodes: int = 10,
    max_steps: int = 1000,
    seed: int | None = None,
    exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    reward_key=("next", "reward"),
) -> EvalResult:
    """Run ``num_episodes`` full episodes and return their (undiscounted, env-reward) returns.

    ``policy=None`` acts uniformly at random (the random baseline of the normalised score); with ``seed`` those
    actions come from torch's generator seeded with ``seed`` inside a forked RNG, so the baseline is reproducible
    and the caller's random stream is left as it was. Episodes end on termination *or* truncation (the env's time
    limit), never cut early by ``max_steps`` unless the env has no time limit of its own.
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}.")
    if seed is not None:
        env.set_seed(seed)
    if policy is None and seed is not None:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return evaluate(
                None,
                env,
                num_episodes=num_episodes,
                max_steps=max_steps,
                exploration=exploration,
                reward_key=reward_key,
            )
    returns, lengths = [], []
    with set_exploration_type(exploration):
        for _ in range(num_episodes):
            td = env.rollout(max_steps, policy, break_when_any_done=True, auto_cast_to_device=True)
            returns.append(float(td.get(reward_key).sum()))
            lengths.append(int(td.shape[-1]))
    t = torch.tensor(returns)
    return EvalResult(
        mean_return=float(t.mean()),
        std_return=float(t.std(unbiased=False)) if len(returns) > 1 else 0.0,
        returns=returns,
        lengths=lengths,
    )


class BatchedEvaluator:
    """Deterministic evaluation of all episodes in lock-step: one policy call per step for every live episode.

    For gymnasium ids it steps ``gymnasium.make(env_id)`` envs directly (the same env ``make_env`` wraps, time
    limit included) and feeds the policy a TensorDict with the float32 ``observation`` and, with ``obs_norm``,
    ``observation_norm`` -- what the policy reads in ``make_env(env_id, obs_norm=obs_norm)``. An episode ends on
    termination or truncation (or ``max_steps``) and leaves the batch. The per-step cost of TorchRL's env
    wrappers, transforms and a batch-1 policy call is paid once per step for all episodes instead of once per
    episode step: on HalfCheetah-v5 with 10 episodes it is several times faster than :func:`evaluate`
    (``tests/test_eval.py`` checks the returns against a step-by-step reference).

    Episode ``k`` of a call with ``seed`` resets with a seed drawn from ``(seed, k)``; ``seed=None`` leaves
    resets unseeded. dm-control ids (and any id that is not gymnasium's) fall back to :func:`evaluate` on
    ``make_env``.

    Args:
        env_id: the env id, as for :func:`torchrl_irl.envs.make_env`.
        obs_norm: the frozen observation statistics the policy was trained with, or ``None``.
        max_steps: cap on an episode's length (the env's own time limit applies first).

    Call it with a TorchRL policy (deterministic actions are taken: the distribution's mode), ``num_episodes``
    and ``seed``; it returns an :class:`EvalResult` (``mean_return``, ``std_return``, ``returns``, ``lengths``).
    Keep one evaluator for a run (its envs are reused) and :meth:`close` it at the end.

    Examples:
        >>> from torchrl_irl.data import load_expert, load_metadata
        >>> evaluator = BatchedEvaluator("Pendulum-v1")
        >>> res = evaluator(load_expert("Pendulum-v1"), num_episodes=4, seed=0)
        >>> meta = load_metadata("Pendulum-v1")
        >>> score = normalized_score(res.mean_return, meta["expert_return_mean"], meta["random_return_mean"])
        >>> len(res.returns), score > 0.5
        (4, True)
        >>> evaluator.close()
    """

    def __init__(self, env_id: str, *, obs_norm=None, max_steps: int = 1000) -> None:
        self.env_id = env_id
        self.obs_norm = obs_norm
        self.max_steps = max_steps
        self.gym = parse_env_id(env_id)[0] == "gym"
        self._envs: list = []
        self._fallback: EnvBase | None = None

    def _gym_envs(self, n: int) -> list:
        import gymnasium as gym

        while len(self._envs) < n:
            self._envs.append(gym.make(self.env_id))
        return self._envs[:n]

    @torch.no_grad()
    def __call__(
        self,
        policy: Callable[[TensorDictBase], TensorDictBase],
        *,
        num_episodes: int = 10,
        seed: int | None = None,
        exploration: ExplorationType = ExplorationType.DETERMINISTIC,
    ) -> EvalResult:
        if num_episodes < 1:
            raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}.")
        if policy is None:
            raise ValueError("policy: BatchedEvaluator needs a policy; use evaluate(None, env) for a random one.")
        if not self.gym:
            if self._fallback is None:
                self._fallback = make_env(self.env_id, obs_norm=self.obs_norm)
            return evaluate(
                policy,
                self._fallback,
                num_episodes=num_episodes,
                max_steps=self.max_steps,
                seed=seed,
                exploration=exploration,
            )
        from gymnasium.spaces import Discrete

        envs = self._gym_envs(num_episodes)
        discrete = isinstance(envs[0].action_space, Discrete)
        obs = []
        for k, env in enumerate(envs):
            o, _ = env.reset(seed=None if seed is None else episode_seed(seed, k))
            obs.append(o)
        returns = np.zeros(num_episodes)
        lengths = np.zeros(num_episodes, dtype=np.int64)
        live = list(range(num_episodes))
        device = module_device(policy)  # a GPU policy: observations go there, actions come back to the CPU
        with set_exploration_type(exploration):
            while live:
                x = torch.as_tensor(np.stack([obs[i] for i in live]), dtype=torch.float32)
                td = TensorDict({"observation": x}, batch_size=[len(live)])
                if self.obs_norm is not None:
                    td[NORM_KEY] = (x - self.obs_norm.loc) / self.obs_norm.scale
                action = policy(to_device(td, device))["action"]
                if discrete:
                    action = action.argmax(-1) if action.ndim > 1 else action  # one-hot -> index
                action = action.cpu().numpy()
                still = []
                for j, i in enumerate(live):
                    o, r, terminated, truncated, _ = envs[i].step(action[j])
                    obs[i] = o
                    returns[i] += float(r)
                    lengths[i] += 1
                    if not (terminated or truncated or lengths[i] >= self.max_steps):
                        still.append(i)
                live = still
        t = torch.as_tensor(returns)
        return EvalResult(
            mean_return=float(t.mean()),
            std_return=float(t.std(unbiased=False)) if num_episodes > 1 else 0.0,
            returns=returns.tolist(),
            lengths=lengths.tolist(),
        )

    def close(self) -> None:
        for env in self._envs:
            env.close()
        self._envs.clear()
        if self._fallback is not None:
            self._fallback.close()
            self._fallback = None


def evaluate_batched(
    policy: Callable[[TensorDictBase], TensorDictBase],
    env_id: str,
    *,
    obs_norm=None,
    num_episodes: int = 10,
    max_steps: int = 1000,
    seed: int | None = None,
) -> EvalResult:
    """One-off :class:`BatchedEvaluator` call (recipes keep an evaluator to reuse its envs)."""
    evaluator = BatchedEvaluator(env_id, obs_norm=obs_norm, max_steps=max_steps)
    try:
        return evaluator(policy, num_episodes=num_episodes, seed=seed)
    finally:
        evaluator.close()


def configure_headless_rendering() -> str:
    """Select MuJoCo's software renderer (``MUJOCO_GL=osmesa``, Debian's ``libosmesa6``) when no display is set.

    Call it before the first renderer is made (:func:`render_episode` does); an explicit ``MUJOCO_GL`` is kept.
    Returns the backend in use.
    """
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "osmesa"
    if os.environ.get("MUJOCO_GL") == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return os.environ.get("MUJOCO_GL", "glfw")


@torch.no_grad()
def render_episode(
    policy: Callable[[TensorDictBase], TensorDictBase],
    env_id: str,
    *,
    obs_norm=None,
    max_steps: int = 200,
    width: int = 96,
    height: int = 96,
    seed: int = 0,
) -> torch.Tensor:
    """One deterministic episode of a gymnasium env, rendered: ``uint8 [T, H, W, 3]`` (first ``max_steps`` steps).

    The policy sees what :class:`BatchedEvaluator` feeds it (float32 ``observation``, ``observation_norm`` with
    ``obs_norm``). MuJoCo envs render offscreen; without a display :func:`configure_headless_rendering` selects
    OSMesa (Debian: ``apt-get install libosmesa6``).

    Raises:
        ValueError: ``env_id`` is not a gymnasium id (dm-control videos are not supported yet).
        RuntimeError: the env cannot render here (the message says what to install).
    """
    import gymnasium as gym

    if parse_env_id(env_id)[0] != "gym":
        raise ValueError(f"render_episode: gymnasium ids only for now, got {env_id!r}.")
    configure_headless_rendering()  # read when the renderer is made, below
    try:
        env = gym.make(env_id, render_mode="rgb_array", width=width, height=height)
    except TypeError:  # envs without a configurable frame size (classic control)
        env = gym.make(env_id, render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=seed)
        frames = []
        try:
            frames.append(env.render())
        except Exception as err:  # noqa: BLE001 - renderers raise many types; the message below is the point
            raise RuntimeError(
                f"render_episode: {env_id} cannot render on this machine ({type(err).__name__}: {err}). Without a "
                "display install Debian's libosmesa6 (apt-get install libosmesa6) and run with MUJOCO_GL=osmesa; "
                "classic-control envs need pygame."
            ) from err
        discrete = isinstance(env.action_space, gym.spaces.Discrete)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for _ in range(max_steps):
                x = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
                td = TensorDict({"observation": x}, batch_size=[1])
                if obs_norm is not None:
                    td[NORM_KEY] = (x - obs_norm.loc) / obs_norm.scale
                action = policy(to_device(td, module_device(policy)))["action"][0]
                if discrete:
                    action = action.argmax(-1) if action.ndim else action
                obs, _, terminated, truncated, _ = env.step(action.cpu().numpy())
                frames.append(env.render())
                if terminated or truncated:
                    break
    finally:
        env.close()
    return torch.as_tensor(np.stack(frames))


def gif_summary(tag: str, frames: torch.Tensor, *, fps: int = 25):
    """A TensorBoard summary holding ``frames`` (``uint8 [T, H, W, 3]``) as an animated GIF -- what
    ``SummaryWriter.add_video`` writes, encoded with Pillow (a TensorBoard dependency) instead of moviepy.

    Write it with ``writer.file_writer.add_summary(gif_summary(...), step)``; TensorBoard shows it under Images.
    """
    import io

    from PIL import Image
    from tensorboard.compat.proto.summary_pb2 import Summary

    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != torch.uint8:
        raise ValueError(f"frames: expected uint8 [T, H, W, 3], got {frames.dtype} {tuple(frames.shape)}.")
    images = [Image.fromarray(f.numpy()) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    t, h, w, c = frames.shape
    image = Summary.Image(height=h, width=w, colorspace=c, encoded_image_string=buf.getvalue())
    return Summary(value=[Summary.Value(tag=tag, image=image)])
