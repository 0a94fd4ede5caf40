"""Evaluating a trained agent on any Gymnasium env, with its goal images and
success signal."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .collect import _frame, _reset_seed


@dataclass
class EvalResult:
    """Episodes of one agent: success and steps per episode, and the
    planning seconds of every decision that planned."""

    success: list[bool] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    planning_seconds: list[float] = field(default_factory=list)

    @property
    def episodes(self) -> int:
        return len(self.success)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success)) if self.success else 0.0

    @property
    def mean_steps_successful(self) -> float | None:
        s = [n for n, ok in zip(self.steps, self.success) if ok]
        return float(np.mean(s)) if s else None


def _success(info: dict[str, Any], key: str | None) -> bool:
    if key is not None:
        return bool(info.get(key, False))
    return bool(info.get("success", info.get("is_success", False)))


def evaluate(
    agent: Any,
    env: Any,
    episodes: int,
    seed: int = 0,
    *,
    goal_fn: Callable[[Any, Any, dict[str, Any]], np.ndarray] | None = None,
    success_key: str | None = None,
    max_steps: int | None = None,
    image_key: str | None = None,
) -> EvalResult:
    """Runs ``agent`` (an :class:`elast.Agent`) for ``episodes`` episodes.

    Each episode resets ``env`` with a seed derived from ``seed``, takes
    the goal frame from ``info["goal"]`` (elast's envs) or from
    ``goal_fn(env, obs, info)``, and steps until the success signal
    (``info[success_key]``, default ``success`` or ``is_success``), the
    env's end, or ``max_steps`` (default: the env's ``max_steps`` or its
    spec's ``max_episode_steps``). Actions in [-1, 1] are mapped onto the
    env's ``Box``. elast's envs also hand the agent the scene image, and
    the oracle the true states.
    """
    box = env.action_space
    low, high = np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)
    limit = max_steps
    if limit is None:
        try:
            limit = env.get_wrapper_attr("max_steps")
        except AttributeError:
            limit = getattr(env, "max_steps", None)
    if limit is None:
        limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    # Only the oracle reads true states; other envs' info["state"] may be anything.
    wants_state = getattr(agent, "method", None) == "oracle"
    flat = lambda v: None if v is None else [float(x) for x in np.ravel(v)]  # noqa: E731
    if not limit:
        raise ValueError("the env has no step limit: pass max_steps=")
    result = EvalResult()
    for e in range(episodes):
        obs, info = env.reset(seed=_reset_seed(seed, e))
        if goal_fn is not None:
            goal = goal_fn(env, obs, info)
        elif "goal" in info:
            goal = info["goal"]
        else:
            raise ValueError("the env's reset info has no 'goal' frame: pass goal_fn=")
        agent.reset(
            _frame(goal, image_key),
            scene_image=info.get("scene"),
            goal_state=flat(info.get("goal_state")) if wants_state else None,
            context=flat(info.get("context")) if wants_state else None,
            max_steps=int(limit),
            seed=_reset_seed(seed, e) ^ 0x5EED,
        )
        ok, steps = False, 0
        while steps < limit:
            state = flat(info.get("state")) if wants_state else None
            a = np.asarray(agent.act(_frame(obs, image_key), state=state), np.float64)
            t = agent.last_planning_seconds()
            if t is not None:
                result.planning_seconds.append(t)
            scaled = low + (np.clip(a, -1.0, 1.0) + 1.0) / 2.0 * (high - low)
            obs, _, terminated, truncated, info = env.step(scaled.astype(box.dtype))
            steps += 1
            if _success(info, success_key):
                ok = True
                break
            if terminated or truncated:
                break
        result.success.append(ok)
        result.steps.append(steps)
    return result
