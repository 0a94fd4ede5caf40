"""Datasets from any Gymnasium env with image observations."""

from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np

from ._elast import episode_actions, write_dataset


def _frame(obs: Any, key: str | None) -> np.ndarray:
    if isinstance(obs, dict):
        if key is None:
            for k in ("pixels", "image", "rgb"):
                if k in obs:
                    key = k
                    break
        if key is None or key not in obs:
            raise ValueError(f"observation is a dict with keys {sorted(obs)}: name the image with image_key=")
        obs = obs[key]
    img = np.asarray(obs)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or img.shape[0] != img.shape[1]:
        raise ValueError(
            f"observation of shape {img.shape} and dtype {img.dtype}: elast needs square RGB uint8 "
            "frames [S, S, 3] (set the env's render size, e.g. observation_width=64)"
        )
    if img.shape[0] % 16 != 0:
        raise ValueError(f"frames of {img.shape[0]} px: the encoder needs a multiple of 16 (64 is the paper's)")
    return img


def _reset_seed(seed: int, episode: int) -> int:
    return int(np.random.SeedSequence([seed, episode]).generate_state(1, dtype=np.uint32)[0])


def collect(
    env: Any,
    episodes: int,
    episode_len: int,
    seed: int,
    path: str | os.PathLike,
    *,
    env_id: str | None = None,
    image_key: str | None = None,
    state_fn: Callable[[Any], np.ndarray] | None = None,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Collects ``episodes`` random episodes of up to ``episode_len`` frames
    from ``env`` into the project's npz format at ``path``; returns the
    number of frames.

    Actions follow the paper's random process (a uniform start in [-1, 1],
    then Gaussian steps, clipped; ``elast.episode_actions``), mapped
    linearly onto the env's ``Box`` action space; the dataset stores them
    in [-1, 1], as the agents act. Each episode starts with
    ``env.reset(seed=...)`` of a seed derived from ``seed`` and its index,
    and ends early if the env terminates or truncates. Observations must be
    square RGB uint8 frames (or a dict holding one under ``image_key``,
    default ``pixels``/``image``/``rgb``). ``state_fn(env)``, if given,
    records a true state per frame (for diagnosis only). ``elast train``
    (or :func:`elast.train`) learns on the file; its env is
    ``gym:<env_id>`` (default ``env.spec.id``).
    """
    from gymnasium import spaces

    box = env.action_space
    if not isinstance(box, spaces.Box) or len(box.shape) != 1:
        raise ValueError(f"action space {box}: elast needs a 1-D continuous Box")
    low, high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError(f"action space {box}: needs finite bounds, high > low")
    if episodes < 1 or episode_len < 2:
        raise ValueError(f"episodes={episodes}, episode_len={episode_len}: need >= 1 episode of >= 2 frames")
    from .gym import ElastEnv

    inner = getattr(env, "unwrapped", env)
    if isinstance(inner, ElastEnv):
        if inner.sim.context_dim > 0:
            raise ValueError(
                f"{inner.sim.name} is a context env: elast.collect records no scene per episode; "
                "use `elast collect` for its dataset"
            )
        if env_id is None:
            # The world's key (a custom layout's name and hash) and the
            # suite its starts come from, never a built-in id for a custom world.
            env_id = f"elast/{inner.sim.key}" + (f"-{inner.sim.level}" if inner.sim.level else "")
    if env_id is None:
        spec = getattr(env, "spec", None)
        env_id = getattr(spec, "id", None)
        if env_id is None:
            raise ValueError("the env has no spec.id: name it with env_id=")
    dim = box.shape[0]
    frames: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    states: list[np.ndarray] = []
    lengths: list[int] = []
    for e in range(episodes):
        obs, _ = env.reset(seed=_reset_seed(seed, e))
        acts = np.asarray(episode_actions(seed, e, dim, episode_len), np.float32)
        ep_frames = [_frame(obs, image_key)]
        ep_states = [np.asarray(state_fn(env), np.float32)] if state_fn else []
        for t in range(episode_len - 1):
            scaled = low + (acts[t].astype(np.float64) + 1.0) / 2.0 * (high - low)
            obs, _, terminated, truncated, _ = env.step(scaled.astype(box.dtype))
            ep_frames.append(_frame(obs, image_key))
            if state_fn:
                ep_states.append(np.asarray(state_fn(env), np.float32))
            if terminated or truncated:
                break
        n = len(ep_frames)
        if n < 2:
            continue
        ep_actions = acts[:n].copy()
        ep_actions[n - 1] = 0.0  # the last frame has no action
        frames.extend(ep_frames)
        actions.append(ep_actions)
        states.extend(ep_states)
        lengths.append(n)
        if progress:
            progress(e + 1)
    if not lengths:
        raise ValueError("no episode had 2 frames or more")
    return write_dataset(
        os.fspath(path),
        env_id,
        np.stack(frames),
        np.concatenate(actions),
        lengths,
        seed,
        np.stack(states) if state_fn else None,
    )
