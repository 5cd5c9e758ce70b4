"""`train --tensorboard`: the event files read back by the tensorboard package equal the CSVs."""

import csv
import math
import struct

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from conftest import run_cli, spec

PPO_TAGS = {
    "mean_return": "Reward / Total reward (mean)",
    "episodes": "Episode / Episodes ended",
    "policy_loss": "Loss / Policy loss",
    "value_loss": "Loss / Value loss",
    "entropy_loss": "Loss / Entropy loss",
    "kl": "Policy / KL divergence (mean)",
    "learning_rate": "Learning / Learning rate",
    "std": "Policy / Standard deviation",
}
SAC_TAGS = {
    "mean_return": "Reward / Total reward (mean)",
    "episodes": "Episode / Episodes ended",
    "critic_loss": "Loss / Critic loss",
    "actor_loss": "Loss / Policy loss",
    "entropy_loss": "Loss / Entropy loss",
    "alpha": "Coefficient / Entropy coefficient",
    "q_mean": "Q-network / Q1 (mean)",
    "learning_rate": "Learning / Policy learning rate",
    "std": "Policy / Standard deviation",
}
NOT_CURVES = {"checkpoint", "update", "timestep", "env_steps", "spec_hash", "crate_version"}


def f32(text: str) -> int:
    """The bits of the CSV cell as float32 (NaNs compared as one value)."""
    x = float(text)
    return -1 if math.isnan(x) else struct.unpack("<I", struct.pack("<f", x))[0]


def read_back(tb):
    acc = EventAccumulator(str(tb), size_guidance={"scalars": 0})
    acc.Reload()
    return {
        tag: [(e.step, -1 if math.isnan(e.value) else f32(repr(e.value))) for e in acc.Scalars(tag)]
        for tag in acc.Tags()["scalars"]
    }


@pytest.mark.parametrize("name,tags", [("ci-ppo.toml", PPO_TAGS), ("ci-sac.toml", SAC_TAGS)])
def test_event_files_equal_train_and_checkpoints_csv(ductbench_bin, tmp_path, name, tags):
    out = tmp_path / "run"
    r = run_cli(
        ductbench_bin, "train", "--spec", spec(name), "--seed", "1", "--out", str(out),
        "--quiet", "--tensorboard",
    )
    assert r.returncode == 0, r.stderr
    files = list((out / "tb").glob("events.out.tfevents.*"))
    assert len(files) == 1
    got = read_back(out / "tb")
    with open(out / "train.csv") as f:
        train = list(csv.DictReader(f))
    with open(out / "checkpoints.csv") as f:
        evals = list(csv.DictReader(f))
    assert set(train[0]) - NOT_CURVES == set(tags)
    want = {
        tag: [(int(row["env_steps"]), f32(row[col])) for row in train] for col, tag in tags.items()
    }
    for col in set(evals[0]) - NOT_CURVES:
        want[f"Eval / {col}"] = [(int(row["env_steps"]), f32(row[col])) for row in evals]
    assert set(got) == set(want)
    for tag in want:
        assert got[tag] == want[tag], tag
    assert len(want["Eval / finish_rate"]) == len(evals) >= 2

    # A second invocation (resume of a complete run) rewrites the curves into one new file.
    r = run_cli(
        ductbench_bin, "train", "--spec", spec(name), "--seed", "1", "--out", str(out),
        "--quiet", "--resume", "--tensorboard", str(tmp_path / "tb2"),
    )
    assert r.returncode == 0, r.stderr
    assert read_back(tmp_path / "tb2") == got
    assert not (out / "tb2").exists()
