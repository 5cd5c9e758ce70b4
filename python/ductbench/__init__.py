"""ductbench from Python: the duct-flight env of the Rust core as a Gymnasium env.

``import ductbench`` registers ``ductbench/Duct-v0``:

* ``gymnasium.make("ductbench/Duct-v0", spec="bench-spec/paper-ppo.toml", overrides={...})``
  gives one env (:class:`DuctEnv`) on the training ducts; ``split="eval"`` gives the
  evaluation ducts ``ductbench fly`` and the evaluations fly (never train on those);
* ``gymnasium.make_vec("ductbench/Duct-v0", num_envs=4096,
  vectorization_mode="vector_entry_point", threads=2)`` gives the Rust batch
  (:class:`DuctVectorEnv`: same-step autoreset, fresh arrays unless ``copy=False``);
  ``vectorization_mode="sync"`` gives a ``SyncVectorEnv`` of :class:`DuctEnv` that flies the
  same ducts for the same seed (with ``vector_kwargs={"autoreset_mode":
  gymnasium.vector.AutoresetMode.SAME_STEP}`` the same steps too).

Every number comes from the Rust core: the same spec, seed and episode give the bytes of the
``ductbench`` command line.
"""

import gymnasium as gym

from ._ductbench import ACT_DIM, CRATE_VERSION, ENDINGS, OBS_DIM, TERM_NAMES
from .envs import SPLITS, DuctEnv, DuctVectorEnv, SlotCounter, overrides_to_sets

__all__ = [
    "ACT_DIM",
    "CRATE_VERSION",
    "ENDINGS",
    "OBS_DIM",
    "SPLITS",
    "TERM_NAMES",
    "DuctEnv",
    "DuctVectorEnv",
    "SlotCounter",
    "overrides_to_sets",
]
__version__ = CRATE_VERSION

ENV_ID = "ductbench/Duct-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="ductbench.envs:DuctEnv",
        vector_entry_point="ductbench.envs:DuctVectorEnv",
        # The MDP has its own time limit (`env.episode_steps`, reported as `truncated`).
        max_episode_steps=None,
        # Numbers the sub-envs of one `make_vec(..., vectorization_mode="sync")` call with
        # their batch slots (make_vec deep-copies it once per call; see SlotCounter).
        kwargs={"slots": SlotCounter()},
    )
