"""The safe defaults: the training split unless evaluation is asked for, fresh arrays unless
views are asked for, the same ducts from both `make_vec` modes, Gymnasium 1.x's same-step
`final_obs` / `final_info`."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ductbench
from conftest import spec

ID = "ductbench/Duct-v0"
CI = spec("ci-ppo.toml")
# Short episodes, so a few dozen steps hold several ends (truncations and violations).
SHORT = {"env.episode_steps": 12}


def actions(seed, steps, n, lo=-1.2, hi=1.2):
    return np.random.default_rng(seed).uniform(lo, hi, (steps, n, 4)).astype(np.float32)


def test_default_split_is_train_and_eval_is_explicit():
    env = gym.make(ID, spec=CI)
    obs, info = env.reset(seed=4)
    assert info["split"] == "train" and env.unwrapped.split == "train"
    train, _ = gym.make(ID, spec=CI, split="train").reset(seed=4)
    ev, ev_info = gym.make(ID, spec=CI, split="eval").reset(seed=4)
    assert ev_info["split"] == "eval"
    assert obs.tobytes() == train.tobytes()
    assert obs.tobytes() != ev.tobytes()
    # Evaluation for one reset by its option; the next reset is back on the env's split.
    once, info = env.reset(seed=4, options={"split": "eval"})
    assert info["split"] == "eval" and once.tobytes() == ev.tobytes()
    _, info = env.reset()
    assert info["split"] == "train" and info["episode"] == 1
    # The default env's first duct is env 0's of the batch under the same seed.
    vec = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", spec=CI)
    vobs, _ = vec.reset(seed=4)
    assert vobs[0].tobytes() == obs.tobytes()
    with pytest.raises(ValueError, match=r"^split 'test': allowed 'train' or 'eval'$"):
        gym.make(ID, spec=CI, split="test")
    with pytest.raises(ValueError, match="split 'test'"):
        env.reset(options={"split": "test"})
    with pytest.raises(ValueError, match=r"split 'eval': allowed 'train' \(the batch"):
        gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", spec=CI,
                     split="eval")


def test_vector_arrays_are_fresh_copies_unless_views_are_asked_for():
    n = 8
    acts = actions(0, 3, n)
    env = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", spec=CI)
    assert env.unwrapped.copy is True
    obs, _ = env.reset(seed=3)
    first = obs.copy()
    next_obs, rew, term, trunc, info = env.step(acts[0])
    kept = [next_obs, rew, term, trunc, info["reward_terms"]["progress"], info["waypoints"]]
    snap = [x.copy() for x in kept]
    obs = next_obs  # CleanRL's loop keeps the last step's observation
    later, rew2, *_ = env.step(acts[1])
    env.step(acts[2])
    env.reset()
    assert obs.tobytes() == snap[0].tobytes() and first.tobytes() != later.tobytes()
    for x, s in zip(kept, snap):
        assert x.tobytes() == s.tobytes() and x.flags.writeable and x.flags.owndata
    assert not np.shares_memory(next_obs, later) and not np.shares_memory(rew, rew2)

    # copy=False: read-only views of the batch's buffers, which the next step overwrites.
    views = gym.make_vec(
        ID, num_envs=n, vectorization_mode="vector_entry_point", spec=CI, copy=False
    )
    assert views.unwrapped.copy is False
    views.reset(seed=3)
    o1, r1, *_ , i1 = views.step(acts[0])
    assert o1.tobytes() == snap[0].tobytes() and r1.tobytes() == snap[1].tobytes()
    assert not o1.flags.writeable and not r1.flags.writeable
    o2, r2, *_ = views.step(acts[1])
    assert np.shares_memory(o1, o2) and np.shares_memory(r1, r2)
    assert o1.tobytes() == later.tobytes() != snap[0].tobytes()  # changed under the caller
    i2 = views.step(acts[2])[4]
    assert np.shares_memory(i1["reward_terms"]["progress"], i2["reward_terms"]["progress"])


def make_both(n, seed, same_step=True, **kw):
    common = dict(num_envs=n, spec=CI, seed=seed, overrides=SHORT, **kw)
    vec = gym.make_vec(ID, vectorization_mode="vector_entry_point", threads=2, **common)
    vk = {"autoreset_mode": AutoresetMode.SAME_STEP} if same_step else {}
    sync = gym.make_vec(ID, vectorization_mode="sync", vector_kwargs=vk, **common)
    return vec, sync


def test_sync_sub_envs_are_the_batch_slots_in_order():
    _, a = make_both(5, 0)
    _, b = make_both(3, 0)
    assert [e.unwrapped.env_index for e in a.envs] == [0, 1, 2, 3, 4]
    assert [e.unwrapped.env_index for e in b.envs] == [0, 1, 2]
    assert gym.make(ID, spec=CI).unwrapped.env_index == 0
    assert gym.make(a.envs[3].spec).unwrapped.env_index == 0  # a copied spec: a fresh counter
    assert gym.make(ID, spec=CI, env_index=7).unwrapped.env_index == 7
    gym.make(ID, spec=CI).spec.to_json()  # the counter is JSON too


def test_make_vec_sync_and_vector_entry_point_are_identical_with_same_step_autoreset():
    n, seed, steps = 6, 13, 60
    vec, sync = make_both(n, seed)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    vo, _ = vec.reset(seed=seed)
    so, sinfo = sync.reset(seed=seed)
    assert vo.tobytes() == so.tobytes()
    assert list(sinfo["seed"]) == [seed] * n and list(sinfo["env_index"]) == list(range(n))
    ends = 0
    for a in actions(1, steps, n):
        vo, vr, vt, vu, vi = vec.step(a)
        so, sr, st, su, si = sync.step(a)
        assert vo.tobytes() == so.tobytes()
        assert vr.tobytes() == sr.tobytes()
        assert (vt == st).all() and (vu == su).all()
        assert ("final_obs" in vi) == ("final_obs" in si) == bool((vt | vu).any())
        if "final_obs" not in vi:
            continue
        m = vi["_final_obs"]
        ends += int(m.sum())
        assert (m == si["_final_obs"]).all() and (m == vi["_final_info"]).all()
        assert (m == si["_final_info"]).all()
        assert np.stack(si["final_obs"][m]).tobytes() == vi["final_obs"][m].tobytes()
        vf, sf = vi["final_info"], si["final_info"]
        for k in ductbench.TERM_NAMES:
            assert vf["reward_terms"][k][m].tobytes() == sf["reward_terms"][k][m].tobytes()
        assert (vf["waypoints"][m] == sf["waypoints"][m]).all()
        assert list(np.array(ductbench.ENDINGS)[vf["ending"][m]]) == list(sf["ending"][m])
    assert ends > n  # several auto-resets per env on average
    # A reset without a seed: every env on its next episode, in both.
    vo, _ = vec.reset()
    so, sinfo = sync.reset()
    assert vo.tobytes() == so.tobytes()
    assert list(sinfo["episode"]) == vec.unwrapped.episodes


def test_make_vec_sync_default_next_step_is_identical_up_to_each_first_end():
    """Gymnasium's default `SyncVectorEnv` autoreset is NEXT_STEP: the step after an end only
    resets that env (reward 0, action ignored), where the batch resets within the ending step
    (SAME_STEP). Both fly the same ducts, but from an env's first end on, the NEXT_STEP env
    is one step behind and flies each action one step later, so the numbers part. Up to and
    including each env's first end they are identical, and its reset step shows the next
    episode's first observation, the one the batch returned in the ending step."""
    n, seed, steps = 6, 5, 40
    vec, sync = make_both(n, seed, same_step=False)
    assert sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    vo, _ = vec.reset(seed=seed)
    so, _ = sync.reset(seed=seed)
    assert vo.tobytes() == so.tobytes()
    running = np.ones(n, bool)  # not ended yet
    reset_next = {}  # env -> the observation its reset step must show
    for a in actions(2, steps, n):
        vo, vr, vt, vu, vi = vec.step(a)
        so, sr, st, su, si = sync.step(a)
        for i, want in list(reset_next.items()):
            assert so[i].tobytes() == want and sr[i] == 0.0 and not (st[i] or su[i])
            del reset_next[i]
        for i in np.flatnonzero(running):
            assert vr[i] == sr[i] and vt[i] == st[i] and vu[i] == su[i]
            if vt[i] or vu[i]:
                assert vi["_final_obs"][i] and "final_obs" not in si
                assert so[i].tobytes() == vi["final_obs"][i].tobytes()  # NEXT_STEP: obs is final
                reset_next[i] = vo[i].tobytes()
                running[i] = False
            else:
                assert vo[i].tobytes() == so[i].tobytes()
    assert not running.any() and not reset_next  # every env ended and was reset


def single_run(i, seed, acts):
    """Slot i's training episode 0 flown by the single env with batch actions `acts[:, i]`:
    (steps, final obs, last info, the next episode's first obs)."""
    env = gym.make(ID, spec=CI, overrides=SHORT, env_index=i)
    env.reset(seed=seed + i)  # a vector env's seed for slot i
    for t, a in enumerate(acts[:, i]):
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            first, reset_info = env.reset()
            assert reset_info["episode"] == 1 and reset_info["env_index"] == i
            return t + 1, obs, info, first
    raise AssertionError("no episode end")


@pytest.mark.parametrize("copy", [True, False])
def test_final_obs_and_final_info_at_an_episode_end(copy):
    n, seed = 4, 8
    acts = actions(3, 12, n, -0.3, 0.3)
    env = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point", spec=CI,
                     overrides=SHORT, seed=seed, copy=copy)
    )
    env.reset(seed=seed)
    want = [single_run(i, seed, acts) for i in range(n)]
    seen = set()
    for t, a in enumerate(acts):
        obs, rew, term, trunc, info = env.step(a)
        done = term | trunc
        if not done.any():
            assert not {"final_obs", "_final_obs", "final_info", "_final_info"} & set(info)
            continue
        assert (info["_final_obs"] == done).all() and (info["_final_info"] == done).all()
        fi = info["final_info"]
        for i in np.flatnonzero(done):
            if i in seen:
                continue
            seen.add(i)
            steps, final, last, first = want[i]
            assert t + 1 == steps and info["episode"]["l"][i] == steps
            assert info["final_obs"][i].tobytes() == final.tobytes()
            assert obs[i].tobytes() == first.tobytes()  # same-step: the next episode's start
            for k in ductbench.TERM_NAMES:
                assert fi["reward_terms"][k][i] == last["reward_terms"][k]
                assert fi["reward_terms"][f"_{k}"][i]
            assert fi["waypoints"][i] == last["waypoints"] and fi["_waypoints"][i]
            assert ductbench.ENDINGS[fi["ending"][i]] == last["ending"] != ""
            assert fi["deviation_m"][i] == last["deviation_m"]
        if copy:
            # Outside the mask: zeros, as SyncVectorEnv leaves them.
            assert not info["final_obs"][~done].any() and not fi["ending"][~done].any()
            assert info["final_obs"].flags.writeable
    assert seen == set(range(n))
