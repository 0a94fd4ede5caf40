"""elast: Expansive Latent Space Trees, from Python.

The Rust core (``elast._elast``) holds the simulated envs, the trained agents
and the dataset format; this package adds

- Gymnasium envs for the five worlds (``gymnasium.make("elast/BlockS-v0")``,
  registered on import; options ``level``, ``layout``, ``resolution``),
- :class:`Agent` (``Agent.load(run_dir, method="elast")``, ``reset(goal_image)``,
  ``act(image)``, ``last_plan()``),
- :func:`collect` (the paper's random-action dataset from any Gymnasium env
  with image observations and a continuous action box),
- :func:`train` (ELAST's models on such a dataset) and :func:`evaluate`.
"""

from ._elast import (
    ENV_NAMES,
    EXTERNAL_PREFIX,
    Agent,
    ElastError,
    SimEnv,
    __version__,
    episode_actions,
    read_dataset_meta,
    train,
    write_dataset,
)
from .collect import collect
from .evaluate import EvalResult, evaluate
from .gym import ENV_IDS, ElastEnv, register_envs

register_envs()

__all__ = [
    "ENV_IDS",
    "ENV_NAMES",
    "EXTERNAL_PREFIX",
    "Agent",
    "ElastEnv",
    "ElastError",
    "EvalResult",
    "SimEnv",
    "__version__",
    "collect",
    "episode_actions",
    "evaluate",
    "read_dataset_meta",
    "register_envs",
    "train",
    "write_dataset",
]
