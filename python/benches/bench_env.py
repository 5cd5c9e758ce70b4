"""Env steps/s through the Python vector API beside `ductbench bench env`, in the same run.

    python python/benches/bench_env.py [--envs 4096] [--steps 500] [--repeat 5] [--bin target/release/ductbench]

Both step the same spec's batch with random actions from a pool drawn beforehand (no network,
no RNG in the timed loop): each round runs one `bench env` trial per thread count, then one
timed trial of `DuctVectorEnv.step` (numpy actions in, numpy views out, the GIL released
inside, the per-env reward terms and endings recorded) per thread count; the figures are the
medians and bests over the rounds. A benchmark, not a test: the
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


def rust_trial(a) -> dict:
    """One `bench env` run of one trial per thread count: {threads: env steps/s}."""
    out = subprocess.run(
        [a.bin, "bench", "env", "--spec", a.spec, "--envs", str(a.envs), "--steps",
         str(a.steps), "--repeat", "1", "--format", "json"],
        check=True, capture_output=True, text=True, cwd=REPO,
    ).stdout
    return {c["threads"]: c["env_steps_per_s"] for c in json.loads(out)["cases"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(REPO / "bench-spec" / "paper-ppo.toml"))
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "ductbench"))
    a = ap.parse_args()
    threads = [1, 2]
    n = a.envs
    rng = np.random.default_rng(1)
    pool = rng.uniform(-1.0, 1.0, (16, n, 4)).astype(np.float32)
    envs = {}
    for t in threads:
        env = gym.make_vec(
            "ductbench/Duct-v0",
            num_envs=n,
            vectorization_mode="vector_entry_point",
            spec=a.spec,
            seed=1,
            threads=t,
            copy=False,  # the batch's views, as the docstring says (the default copies)
        )
        env.reset(seed=1)
        for k in range(20):
            env.step(pool[k % 16])
        envs[t] = env
    # Rounds of one Rust trial and one Python trial per thread count, so a slow minute of a
    # shared machine falls on both.
    rust = {t: [] for t in threads}
    py = {t: [] for t in threads}
    k = 0
    for _ in range(a.repeat):
        for t, x in rust_trial(a).items():
            rust[t].append(x)
        for t in threads:
            env = envs[t]
            t0 = time.perf_counter()
            for _ in range(a.steps):
                env.step(pool[k % 16])
                k += 1
            py[t].append(n * a.steps / (time.perf_counter() - t0))
    print(f"{n} envs, {a.steps} steps x {a.repeat} rounds, random actions, {Path(a.spec).name}")
    print("threads | bench env (Rust): median, best | Python vector env: median, best | Python / Rust")
    for t in threads:
        rm, pm = statistics.median(rust[t]), statistics.median(py[t])
        print(
            f"{t:7d} | {rm / 1e6:8.2f} M/s, {max(rust[t]) / 1e6:5.2f} M/s"
            f"        | {pm / 1e6:8.2f} M/s, {max(py[t]) / 1e6:5.2f} M/s"
            f"        | {pm / rm:.2f}"
        )


if __name__ == "__main__":
    main()
