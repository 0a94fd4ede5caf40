"""Gymnasium envs for elast's simulated worlds."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._elast import SimEnv

#: Gymnasium ids of the five built-in worlds.
ENV_IDS = {
    "elast/BlockS-v0": "block-s",
    "elast/BlockAsym-v0": "block-asym",
    "elast/BlockParam-v0": "block-param",
    "elast/PlanarRobot-v0": "planar-robot",
    "elast/Cable-v0": "cable",
}


class ElastEnv(gym.Env):
    """One of elast's worlds as a Gymnasium env.

    Every ``reset`` draws a test case of the world's suite (start, goal and
    context, proven solvable by the oracle) from the env's random generator,
    or the case of ``options["case_seed"]``. Observations are the ``[S, S, 3]``
    uint8 frame; ``info["goal"]`` is the goal frame, ``info["success"]`` the
    SPEC's success test, ``info["scene"]`` the scene without the agent (the
    context image). Reward is 1 on success, else 0; the episode terminates
    on success and is truncated at the world's ``max_steps``.

    Args:
        env: a built-in world (``block-s``, ``block-asym``, ``block-param``,
            ``planar-robot``, ``cable``); ignored with ``layout``.
        level: the suite (default the paper-literal one; block-s ``hard``,
            ``medium-strict``; the others ``strict``).
        layout: a block-world layout TOML file (a custom world).
        resolution: the frame side in pixels (64, the paper's).
        render_mode: ``"rgb_array"`` or None.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        env: str = "block-s",
        level: str | None = None,
        layout: str | None = None,
        resolution: int = 64,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: supported are {self.metadata['render_modes']}")
        self.sim = SimEnv(None if layout else env, layout, level, resolution)
        r = self.sim.resolution
        self.observation_space = spaces.Box(0, 255, (r, r, 3), np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, (self.sim.action_dim,), np.float32)
        self.render_mode = render_mode
        self.max_steps = self.sim.max_steps
        self._t = 0
        self._goal: np.ndarray | None = None

    def _info(self, success: bool, distance: float, **extra: Any) -> dict[str, Any]:
        return {
            "goal": None if self._goal is None else self._goal.copy(),
            "success": success,
            "distance": distance,
            "state": np.asarray(self.sim.state(), np.float32),
            "goal_state": np.asarray(self.sim.goal_state(), np.float32),
            "context": np.asarray(self.sim.context(), np.float32),
            "scene": self.sim.scene_image(),
            **extra,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        case_seed = (options or {}).get("case_seed")
        if case_seed is None:
            case_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, self._goal = self.sim.reset(int(case_seed))
        self._t = 0
        info = self._info(
            False, float(self.sim.distance()), case_seed=int(case_seed), witness_steps=self.sim.witness_steps()
        )
        return obs, info

    def step(self, action):
        if self._goal is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        obs, success, distance, blocked, clipped = self.sim.step(a)
        self._t += 1
        terminated = bool(success)
        truncated = not terminated and self._t >= self.max_steps
        info = self._info(bool(success), float(distance), blocked=blocked, clipped=clipped)
        return obs, 1.0 if success else 0.0, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self.sim.render()
        return None


def register_envs() -> None:
    """Registers the five worlds with Gymnasium (idempotent)."""
    for env_id, name in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="elast.gym:ElastEnv", kwargs={"env": name})
