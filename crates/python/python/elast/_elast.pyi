"""Type stubs of the compiled core, ``elast._elast``."""

from os import PathLike
from typing import Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str
ENV_NAMES: list[str]
EXTERNAL_PREFIX: str

class ElastError(ValueError):
    """Bad input (names the flag, file, field or value) or a failed step."""

class SimEnv:
    """One of elast's simulated worlds; ``reset(seed)`` draws a test case."""

    def __init__(
        self,
        env: Optional[str] = None,
        layout: Optional[str | PathLike[str]] = None,
        level: Optional[str] = None,
        resolution: int = 64,
    ) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def key(self) -> str: ...
    @property
    def level(self) -> Optional[str]: ...
    @property
    def max_steps(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def context_dim(self) -> int: ...
    @property
    def resolution(self) -> int: ...
    def reset(self, seed: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8]]:
        """Draws the case of ``seed``; returns (start frame, goal frame)."""
    def step(
        self, action: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.uint8], bool, float, bool, bool]:
        """Returns (frame, success, distance to goal, blocked, clipped)."""
    def render(self) -> npt.NDArray[np.uint8]: ...
    def goal_image(self) -> npt.NDArray[np.uint8]: ...
    def scene_image(self) -> npt.NDArray[np.uint8]: ...
    def state(self) -> list[float]: ...
    def goal_state(self) -> list[float]: ...
    def context(self) -> list[float]: ...
    def distance(self) -> float: ...
    def witness_steps(self) -> int: ...

class Agent:
    """A trained method of a run folder (or Random / the oracle)."""

    @staticmethod
    def load(
        run_dir: Optional[str | PathLike[str]] = None,
        method: str = "elast",
        env: Optional[str] = None,
        layout: Optional[str | PathLike[str]] = None,
    ) -> "Agent": ...
    @property
    def method(self) -> str: ...
    @property
    def env(self) -> str: ...
    @property
    def action_dim(self) -> Optional[int]: ...
    def reset(
        self,
        goal_image: npt.NDArray[np.uint8],
        scene_image: Optional[npt.NDArray[np.uint8]] = None,
        goal_state: Optional[Sequence[float]] = None,
        context: Optional[Sequence[float]] = None,
        max_steps: Optional[int] = None,
        action_dim: Optional[int] = None,
        seed: int = 0,
    ) -> None: ...
    def act(
        self, image: npt.NDArray[np.uint8], state: Optional[Sequence[float]] = None
    ) -> npt.NDArray[np.float32]: ...
    def last_plan(self) -> Optional[npt.NDArray[np.float32]]:
        """The last decision's latent path ``[n, d_z]``."""
    def last_latent(self) -> Optional[npt.NDArray[np.float32]]: ...
    def last_planning_seconds(self) -> Optional[float]: ...

def episode_actions(seed: int, episode: int, dim: int, length: int) -> npt.NDArray[np.float32]:
    """The paper's random actions ``[length, dim]`` in [-1, 1]."""

def write_dataset(
    path: str | PathLike[str],
    env_id: str,
    frames: npt.NDArray[np.uint8],
    actions: npt.NDArray[np.float32],
    episode_lengths: Sequence[int],
    seed: int,
    states: Optional[npt.NDArray[np.float32]] = None,
) -> int:
    """Writes an external env's dataset (.npz); returns its frame count."""

def read_dataset_meta(path: str | PathLike[str]) -> str:
    """A dataset's metadata as JSON text."""

def train(
    data: str | PathLike[str],
    run_dir: str | PathLike[str],
    quick: bool = False,
    seed: Optional[int] = None,
    threads: Optional[int] = None,
    config: Optional[str] = None,
    verbose: bool = True,
) -> str:
    """Trains ELAST's models into ``run_dir/model/``; returns metrics JSON.

    Without ``config`` (a full TrainConfig as JSON, used as given) it trains
    the quick or full preset with its per-env settings: on the cable, episode
    chunks of 8, the encoder's inverse-dynamics term and its multi-step term
    at 0.1; on planar-robot, the inverse-dynamics term and the multi-step
    term at 0.3."""
