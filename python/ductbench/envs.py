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
# The two seed-stream splits of an episode: train on "train", score on "eval".
SPLITS = ("train", "eval")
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


def _slot(field: str, v: Any) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{field} {v!r}: allowed 0..65535 (a batch's env slots)")
    if not 0 <= v < 65535:
        raise ValueError(f"{field} {v!r}: allowed 0..65535 (a batch's env slots)")
    return int(v)


def _split(field: str, v: Any) -> str:
    if v not in SPLITS:
        raise ValueError(f"{field} {v!r}: allowed 'train' or 'eval'")
    return str(v)


class SlotCounter(int):
    """Numbers the sub-envs of one ``gym.make_vec(..., vectorization_mode="sync")`` call 0, 1, …
    in creation order: their batch slots, so that sub-env ``i`` flies the ducts of env ``i`` of
    the Rust vector env.

    Registered as the ``slots`` keyword of ``ductbench/Duct-v0`` (an internal argument: leave it
    out). ``make_vec`` deep-copies the registered spec once per call and hands that copy's
    keywords to each of its ``num_envs`` ``gym.make`` calls, so the sub-envs of one call share
    one counter; ``gym.make`` deep-copies a spec's keywords for each env, and a deep copy is a
    fresh counter, so a single env (also one made from another env's ``spec``) is slot 0. The
    worker processes of ``vectorization_mode="async"`` each hold their own copy: there every
    sub-env is slot 0 (use ``"sync"`` or ``"vector_entry_point"`` for the batch's ducts).

    It is an ``int`` (0) to JSON, so ``env.spec.to_json()`` works (a spec read back from JSON
    has ``slots=0``: slot 0, as from ``gym.make``).
    """

    _next: int

    def __new__(cls) -> "SlotCounter":
        self = super().__new__(cls, 0)
        self._next = 0
        return self

    def take(self) -> int:
        """The next slot (0 first)."""
        i = self._next
        self._next += 1
        return i

    def __deepcopy__(self, memo: dict) -> "SlotCounter":
        return SlotCounter()

    def __repr__(self) -> str:
        return "SlotCounter()"


class DuctEnv(gym.Env):
    """One duct-flight env: observation float32 (20,), action float32 (4,), both in [-1, 1].

    An episode is addressed as in the Rust core, by master seed, env slot, episode index and
    split:

    * ``split="train"`` (default): the training duct ``EpisodeKey::train(master, env_index,
      episode)``, the duct env ``env_index`` of ``ductbench train --seed master``'s batch flies
      as its episode ``episode``: what to train on;
    * ``split="eval"``: the evaluation duct ``EpisodeKey::eval(master, episode)``, the one
      ``ductbench fly --seed master --episode episode`` flies and the evaluations score (its
      stream has no slots). Ask for it explicitly (``gym.make(..., split="eval")``, or
      ``reset(options={"split": "eval"})`` for one episode), and never train on it.

    ``env_index`` (0..65535) is the env's batch slot: 0 from ``gym.make``; sub-env ``i`` of
    ``gym.make_vec(..., vectorization_mode="sync")`` is slot ``i`` (numbered in creation order,
    see :class:`SlotCounter`). Gymnasium's vector envs reset sub-env ``i`` with seed ``s + i``,
    so ``reset(seed=x)`` sets master seed ``x - env_index`` (``x`` itself for slot 0) and
    episode 0: sub-env ``i`` of a sync vector env reset with seed ``s`` flies
    ``EpisodeKey::train(s, i, 0)``, the duct of env ``i`` of :class:`DuctVectorEnv` reset with
    seed ``s``. A reset without a seed starts the next episode (as the batch's auto-reset
    does); ``seed`` (constructor) is the master seed until a seeded reset. ``options`` of a
    reset (that reset only): ``episode`` (0..2^40), ``split``, and ``env_index`` (another
    slot's duct, under the same master seed).

    ``info`` of a reset: ``seed`` (the master seed), ``episode``, ``split``, ``env_index`` and
    ``waypoints`` (0). ``info`` of a step: ``reward_terms`` (the nine weighted terms, summing to
    the reward), ``event`` (``trajectories.csv``'s spelling: ``waypoint``, ``collision``,
    ``violation:tilt``, …, ``finish``, ``timeout`` or ``""``), ``ending`` (the event when the
    episode ended, else ``""``), ``waypoints`` (passed so far) and ``deviation_m``. Every
    returned array is a fresh one.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        spec: str = DEFAULT_SPEC,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        seed: int = 0,
        split: str = "train",
        env_index: int | None = None,
        render_mode: str | None = None,
        slots: SlotCounter | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: allowed None (no rendering)")
        self._split = _split("split", split)
        if env_index is not None:
            self._slot = _slot("env_index", env_index)
        elif isinstance(slots, SlotCounter):
            self._slot = _slot("env_index", slots.take())
        else:
            self._slot = 0
        self._env = Duct(str(spec), overrides_to_sets(overrides))
        self._master = _seed("seed", seed)
        self._next = 0
        self.render_mode = None
        self.observation_space = OBSERVATION_SPACE
        self.action_space = ACTION_SPACE

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        opts = dict(options or {})
        unknown = set(opts) - {"episode", "split", "env_index"}
        if unknown:
            raise ValueError(
                f"reset options {sorted(unknown)}: allowed 'episode', 'split', 'env_index'"
            )
        if seed is not None:
            x = _seed("seed", seed)
            if x < self._slot:
                raise ValueError(
                    f"seed {x} for the env in slot {self._slot}: allowed {self._slot}..2^64 "
                    "(vector envs seed slot i with s + i; the master seed is seed - env_index)"
                )
        super().reset(seed=seed)
        if seed is not None:
            self._master = int(seed) - self._slot
            self._next = 0
        episode = opts.get("episode", self._next)
        if isinstance(episode, bool) or not isinstance(episode, (int, np.integer)) or episode < 0:
            raise ValueError(f"episode {episode!r}: allowed 0..2^40 (the seed streams' episode address)")
        split = _split("split", opts.get("split", self._split))
        env_index = _slot("env_index", opts.get("env_index", self._slot))
        obs = self._env.reset(self._master, int(episode), split == "eval", env_index)
        self._next = int(episode) + 1
        info = {
            "seed": self._master,
            "episode": int(episode),
            "split": split,
            "env_index": env_index,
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
    def split(self) -> str:
        """The split a reset without a ``split`` option flies (``"train"`` unless made with
        ``split="eval"``)."""
        return self._split

    @property
    def env_index(self) -> int:
        """The env's batch slot (see the class notes)."""
        return self._slot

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


def _masked(values: dict, mask: np.ndarray, fresh: bool) -> dict:
    """``values`` (key -> [N] array, or a dict of them) as Gymnasium's vector envs batch infos:
    each key paired with its mask ``_key`` (a fresh copy per key when ``fresh``)."""
    out: dict = {}
    for k, x in values.items():
        out[k] = _masked(x, mask, fresh) if isinstance(x, dict) else x
        out[f"_{k}"] = mask.copy() if fresh else mask
    return out


class DuctVectorEnv(VectorEnv):
    """The Rust batch: ``num_envs`` duct-flight envs stepped together, with the GIL released.

    Env ``i`` flies training episodes ``0, 1, …`` of slot ``i`` under the master seed
    (``EpisodeKey::train(seed, i, k)``: the ducts of ``ductbench train --seed seed``'s batch,
    and of sub-env ``i`` of ``gym.make_vec(..., vectorization_mode="sync")`` with the same
    seed). The batch has training ducts only: evaluate with :class:`DuctEnv` and
    ``split="eval"``. ``reset(seed=s)`` restarts every env on episode 0 of master seed ``s``; a
    reset without a seed starts each env's next episode; ``options={"episodes": [...]}`` puts
    env ``i`` on episode ``episodes[i]``.

    Autoreset is same-step (``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``): an env
    whose episode ends is reset inside that step; the step returns the ended step's reward and
    flags and the new episode's first observation. In a step where some env ended, ``info``
    carries Gymnasium 1.x's same-step keys: ``final_obs`` (float32 [N, 20]; row ``i`` the
    observation env ``i``'s episode ended with) with mask ``_final_obs``, and ``final_info``
    (the ended step's ``reward_terms``, ``waypoints``, ``ending`` and ``deviation_m``, each key
    with its mask as Gymnasium batches infos) with mask ``_final_info``; both masks are
    ``terminated | truncated``, and both keys are absent from a step where no episode ended
    (as from ``SyncVectorEnv``). Where ``SyncVectorEnv`` stores ``final_obs`` as an object
    array of per-env arrays, here it is one float32 array: ``final_obs[i]`` and
    ``final_obs[mask]`` read the same; rows outside the mask are 0.

    ``copy=True`` (default): every returned array is a fresh one that no later call changes,
    as Gymnasium's own vector envs return. ``copy=False``: the arrays are read-only views of
    the batch's own buffers, the same arrays at every step and overwritten by the next
    ``step``/``reset`` (``final_obs`` rows outside the mask hold older episodes' ends): faster
    for a loop that reads each step's arrays before the next, wrong for one that keeps them
    (``obs = next_obs``) unless it copies. ``threads`` (1..256) changes the speed, never a
    result. ``info`` also has, every step and for every env (masks all true), ``reward_terms``
    (name -> float64 [N]), ``waypoints`` (uint32 [N], passed so far; at the end for an env that
    ended), ``ending`` (uint8 [N], an index into ``ductbench.ENDINGS``: 0 while running) and
    ``deviation_m`` (float64 [N]). ``slots`` is the registry's internal argument
    (:class:`SlotCounter`; unused here: env ``i`` is slot ``i``).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        spec: str = DEFAULT_SPEC,
        overrides: Mapping[str, Any] | Sequence[str] | None = None,
        seed: int = 0,
        threads: int = 2,
        copy: bool = True,
        split: str = "train",
        render_mode: str | None = None,
        slots: SlotCounter | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: allowed None (no rendering)")
        if split != "train":
            raise ValueError(
                f"split {split!r}: allowed 'train' (the batch flies training ducts; evaluate "
                "with gym.make(..., split='eval'))"
            )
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
        all_true = np.ones(self.num_envs, np.bool_)
        all_true.setflags(write=False)
        self._all = all_true
        self._step_views = {
            "reward_terms": {n: v["terms"][:, k] for k, n in enumerate(TERM_NAMES)},
            "waypoints": v["waypoints"],
            "ending": v["ending"],
            "deviation_m": v["deviation_m"],
        }
        # The view-mode info of a step, built once (the same arrays every step).
        self._view_info = _masked(self._step_views, all_true, False)
        self._view_final = {
            "final_obs": v["final_obs"],
            "_final_obs": v["ended"],
            "final_info": _masked(self._step_views, v["ended"], False),
            "_final_info": v["ended"],
        }

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self._copy else a

    def _infos(self) -> dict:
        ended = self._views["ended"]
        any_ended = bool(ended.any())
        if not self._copy:
            info = dict(self._view_info)
            if any_ended:
                info.update(self._view_final)
            return info
        sv = self._step_views
        step = {
            "reward_terms": {k: x.copy() for k, x in sv["reward_terms"].items()},
            "waypoints": sv["waypoints"].copy(),
            "ending": sv["ending"].copy(),
            "deviation_m": sv["deviation_m"].copy(),
        }
        info = _masked(step, np.ones(self.num_envs, np.bool_), True)
        if any_ended:
            mask = ended.copy()
            fobs = np.zeros((self.num_envs, OBS_DIM), np.float32)
            fobs[mask] = self._views["final_obs"][mask]

            def only_ended(x):
                if isinstance(x, dict):
                    return {k: only_ended(y) for k, y in x.items()}
                return np.where(mask, x, np.zeros((), x.dtype))

            info["final_obs"] = fobs
            info["_final_obs"] = mask
            info["final_info"] = _masked(only_ended(step), mask, True)
            info["_final_info"] = mask.copy()
        return info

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
    def copy(self) -> bool:
        """Whether the returned arrays are fresh copies (``True``) or the batch's views."""
        return self._copy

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


__all__ = [
    "DEFAULT_SPEC",
    "ENDINGS",
    "SPLITS",
    "DuctEnv",
    "DuctVectorEnv",
    "SlotCounter",
    "overrides_to_sets",
]
