"""Gymnasium ``Env`` and ``VectorEnv`` around the Rust duct-flight env."""

from __future__ import annotations

import json
import math
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._ductbench import ACT_DIM, ENDINGS, OBS_DIM, TERM_NAMES, Duct, DuctBatch

DEFAULT_SPEC = "bench-spec/paper-ppo.toml"
_U64 = 1 << 64

# Every observation is clipped or normalised to [-1, 1] (p_rel/3, unit vector, quaternion,
# v/3, omega/pi, last action); the env clips actions to [-1, 1].
OBSERVATION_SPACE = Box(-1.0, 1.0, (OBS_DIM,), np.float32)
ACTION_SPACE = Box(-1.0, 1.0, (ACT_DIM,), np.float32)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise ValueError(
        f"override value {value!r}: allowed bool, int, float, str or a list of them"
    )


def overrides_to_sets(overrides: Mapping[str, Any] | Sequence[str] | None) -> list[str]:
    """The ``--set section.field=value`` strings of ``overrides``: a mapping
    ``{"env.episode_steps": 1500, "env.heading": "velocity"}`` (values as TOML), or the
    strings themselves (``["env.episode_steps=1500"]``)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={_toml(v)}" for k, v in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    return [str(s) for s in overrides]


def _seed(field: str, seed: Any) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{field} {seed!r}: allowed an integer in 0..2^64 (the master seed)")
    seed = int(seed)
    if not 0 <= seed < _U64:
        raise ValueError(f"{field} {seed}: allowed 0..2^64 (the master seed)")
    return seed


class DuctEnv(gym.Env):
    """One duct-flight env: observation float32 (20,), action float32 (4,), both in [-1, 1].

    ``reset(seed=s)`` starts evaluation episode 0 of master seed ``s`` (the duct of
    ``ductbench fly --seed s --episode 0``); a reset without a seed starts the next episode.
    ``options``: ``episode`` (the episode index, 0..2^40), ``split`` (``"eval"``, default,
    or ``"train"``: the training duct of env ``env_index`` of ``ductbench train --seed s``'s
    batch) and ``env_index``.

    ``info`` of a step: ``reward_terms`` (the nine weighted terms, summing to the reward),
    ``event`` (``trajectories.csv``'s spelling: ``waypoint``, ``collision``,
    ``violation:tilt``, …, ``finish``, ``timeout`` or ``""``), ``ending`` (the event when the
    episode ended, else ``""``), ``waypoints`` (passed so far) and ``deviation_m``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        spec: str = DEFAULT_SPEC,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        seed: int = 0,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: allowed None (no rendering)")
        self._env = Duct(str(spec), overrides_to_sets(overrides))
        self._master = _seed("seed", seed)
        self._next = 0
        self.render_mode = None
        self.observation_space = OBSERVATION_SPACE
        self.action_space = ACTION_SPACE

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = set(opts) - {"episode", "split", "env_index"}
        if unknown:
            raise ValueError(
                f"reset options {sorted(unknown)}: allowed 'episode', 'split', 'env_index'"
            )
        if seed is not None:
            self._master = _seed("seed", seed)
            self._next = 0
        episode = opts.get("episode", self._next)
        if isinstance(episode, bool) or not isinstance(episode, (int, np.integer)) or episode < 0:
            raise ValueError(f"episode {episode!r}: allowed 0..2^40 (the seed streams' episode address)")
        split = opts.get("split", "eval")
        if split not in ("eval", "train"):
            raise ValueError(f"split {split!r}: allowed 'eval' or 'train'")
        env_index = opts.get("env_index", 0)
        if isinstance(env_index, bool) or not isinstance(env_index, (int, np.integer)) or env_index < 0:
            raise ValueError(f"env_index {env_index!r}: allowed 0..65535 (a batch's env slots)")
        obs = self._env.reset(self._master, int(episode), split == "eval", int(env_index))
        self._next = int(episode) + 1
        info = {
            "seed": self._master,
            "episode": int(episode),
            "split": split,
            "waypoints": 0,
        }
        return obs, info

    def step(self, action):
        a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        obs, reward, terminated, truncated, terms, event, waypoints, dev = self._env.step(a)
        info = {
            "reward_terms": dict(zip(TERM_NAMES, terms)),
            "event": event,
            "ending": event if (terminated or truncated) else "",
            "waypoints": waypoints,
            "deviation_m": dev,
        }
        return obs, reward, terminated, truncated, info

    def pilot_action(self) -> np.ndarray:
        """The scripted pilot's action (float32, 4) for the current state: the controller of
        ``ductbench fly --policy scripted``."""
        return self._env.pilot_action()

    def vehicle(self) -> dict[str, np.ndarray]:
        """The vehicle's state, float64: ``position`` (m), ``attitude`` (quaternion, w first,
        body to world), ``velocity`` (m/s, world), ``body_rates`` (rad/s), ``rpm``."""
        p, q, v, w, rpm = self._env.vehicle()
        return {
            "position": np.array(p),
            "attitude": np.array(q),
            "velocity": np.array(v),
            "body_rates": np.array(w),
            "rpm": np.array(rpm),
        }

    @property
    def spec_hash(self) -> str:
        """The content hash of the effective spec (the CSVs' ``spec_hash``)."""
        return self._env.spec_hash

    @property
    def spec_toml(self) -> str:
        """The effective spec (after the overrides) as TOML."""
        return self._env.spec_toml

    @property
    def dt(self) -> float:
        """Control step length, s."""
        return self._env.dt


class DuctVectorEnv(VectorEnv):
    """The Rust batch: ``num_envs`` duct-flight envs stepped together, with the GIL released.

    Env ``i`` flies training episodes ``0, 1, …`` of its slot under the master seed
    (``EpisodeKey::train(seed, i, k)``: the ducts of ``ductbench train --seed seed``'s batch);
    an env whose episode ends is reset in the same step (``AutoresetMode.SAME_STEP``): the
    returned observation is the new episode's, ``info["final_obs"]`` (with the mask
    ``info["_final_obs"]``) holds the ended one's. ``reset(seed=s)`` restarts every env on
    episode 0 of master seed ``s``; a reset without a seed starts each env's next episode.

    With ``copy=False`` (default) the returned arrays are read-only views of the batch's own
    buffers, the same arrays at every step and overwritten by the next ``step``/``reset``:
    copy what you keep (``copy=True`` returns copies). ``threads`` (1..256) changes the speed,
    never a result. ``info`` also has ``reward_terms`` (name -> float64 [N]), ``waypoints``
    (uint32 [N], passed so far; at the end for an env that ended), ``ending`` (uint8 [N], an
    index into ``ductbench.ENDINGS``: 0 while running) and ``deviation_m``.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        spec: str = DEFAULT_SPEC,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        seed: int = 0,
        threads: int = 2,
        copy: bool = False,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: allowed None (no rendering)")
        for name, v in (("num_envs", num_envs), ("threads", threads)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"{name} {v!r}: allowed an integer")
            if v < 0:
                raise ValueError(
                    f"{name} {v}: allowed "
                    + ("1..=65535" if name == "num_envs" else "1..=256")
                )
        self._b = DuctBatch(
            str(spec), overrides_to_sets(overrides), int(num_envs), _seed("seed", seed), int(threads)
        )
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.single_observation_space = OBSERVATION_SPACE
        self.single_action_space = ACTION_SPACE
        self.observation_space = batch_space(OBSERVATION_SPACE, self.num_envs)
        self.action_space = batch_space(ACTION_SPACE, self.num_envs)
        self._copy = bool(copy)
        self._started = False
        v = self._b.views()
        self._views = v
        self._info = {
            "final_obs": v["final_obs"],
            "_final_obs": v["ended"],
            "reward_terms": {n: v["terms"][:, k] for k, n in enumerate(TERM_NAMES)},
            "waypoints": v["waypoints"],
            "ending": v["ending"],
            "deviation_m": v["deviation_m"],
        }

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self._copy else a

    def _infos(self) -> dict:
        if not self._copy:
            return dict(self._info)
        i = self._info
        return {
            "final_obs": i["final_obs"].copy(),
            "_final_obs": i["_final_obs"].copy(),
            "reward_terms": {k: x.copy() for k, x in i["reward_terms"].items()},
            "waypoints": i["waypoints"].copy(),
            "ending": i["ending"].copy(),
            "deviation_m": i["deviation_m"].copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            raise ValueError(
                f"seed {seed!r}: allowed one integer, the master seed (env i draws from its "
                "own streams under it)"
            )
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = set(opts) - {"episodes"}
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)}: allowed 'episodes'")
        episodes = opts.get("episodes")
        if episodes is not None:
            episodes = [int(e) for e in episodes]
            if any(e < 0 for e in episodes):
                raise ValueError("episodes: allowed 0..2^40 (the seed streams' episode address)")
        if seed is not None:
            self._b.reset(_seed("seed", seed), episodes)
        elif episodes is not None:
            self._b.reset(self._b.master, episodes)
        elif self._started:
            self._b.reset(self._b.master, [e + 1 for e in self._b.episodes()])
        else:
            self._b.reset(self._b.master, None)
        self._started = True
        return self._out(self._views["obs"]), {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32)
        if a.ndim == 1 and a.size == self.num_envs * ACT_DIM:
            a = a.reshape(self.num_envs, ACT_DIM)
        self._b.step(a)
        self._started = True
        v = self._views
        return (
            self._out(v["obs"]),
            self._out(v["reward"]),
            self._out(v["terminated"]),
            self._out(v["truncated"]),
            self._infos(),
        )

    @property
    def episodes(self) -> list[int]:
        """The training episode index each env is flying."""
        return self._b.episodes()

    @property
    def spec_hash(self) -> str:
        """The content hash of the effective spec."""
        return self._b.spec_hash

    def set_threads(self, threads: int) -> None:
        """Sets the thread count (1..256); results do not depend on it."""
        self._b.set_threads(int(threads))


__all__ = ["DuctEnv", "DuctVectorEnv", "overrides_to_sets", "ENDINGS", "DEFAULT_SPEC"]
