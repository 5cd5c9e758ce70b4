"""Env steps/s through the Python vector API beside `ductbench bench env`, in the same run.

    python python/benches/bench_env.py [--envs 4096] [--steps 500] [--repeat 5] [--bin target/release/ductbench]

Both step the same spec's batch with random actions from a pool drawn beforehand (no network,
no RNG in the timed loop): the Rust figure is `bench env`'s median of its trials, the Python
one the median of timed trials of `DuctVectorEnv.step` (numpy actions in, numpy views out,
the GIL released inside), 1 and 2 threads taken in turns. A benchmark, not a test: the
figures move with the machine's load; compare them only within one run.
"""

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import ductbench  # noqa: F401  (registers ductbench/Duct-v0)

REPO = Path(__file__).resolve().parents[2]


def python_trials(spec: str, n: int, steps: int, repeat: int, threads: list[int]) -> dict:
    rng = np.random.default_rng(1)
    pool = rng.uniform(-1.0, 1.0, (16, n, 4)).astype(np.float32)
    envs = {}
    for t in threads:
        env = gym.make_vec(
            "ductbench/Duct-v0",
            num_envs=n,
            vectorization_mode="vector_entry_point",
            spec=spec,
            seed=1,
            threads=t,
        )
        env.reset(seed=1)
        for k in range(20):
            env.step(pool[k % 16])
        envs[t] = env
    trials = {t: [] for t in threads}
    k = 0
    for _ in range(repeat):
        for t in threads:
            env = envs[t]
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(pool[k % 16])
                k += 1
            trials[t].append(n * steps / (time.perf_counter() - t0))
    return trials


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(REPO / "bench-spec" / "paper-ppo.toml"))
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "ductbench"))
    a = ap.parse_args()
    threads = [1, 2]
    rust = json.loads(
        subprocess.run(
            [a.bin, "bench", "env", "--spec", a.spec, "--envs", str(a.envs), "--steps",
             str(a.steps), "--repeat", str(a.repeat), "--format", "json"],
            check=True, capture_output=True, text=True, cwd=REPO,
        ).stdout
    )
    rust_median = {c["threads"]: c["env_steps_per_s"] for c in rust["cases"]}
    py = python_trials(a.spec, a.envs, a.steps, a.repeat, threads)
    print(f"{a.envs} envs, {a.steps} steps x {a.repeat} trials, random actions, {Path(a.spec).name}")
    print("threads | bench env (Rust) | Python vector env (median, best) | Python / Rust")
    for t in threads:
        med, best = statistics.median(py[t]), max(py[t])
        print(
            f"{t:7d} | {rust_median[t] / 1e6:10.2f} M/s | {med / 1e6:8.2f} M/s, {best / 1e6:5.2f} M/s"
            f"          | {med / rust_median[t]:.2f}"
        )


if __name__ == "__main__":
    main()
