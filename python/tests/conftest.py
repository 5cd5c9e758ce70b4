"""Shared helpers: the repository root, the `ductbench` binary, the CSV float format."""

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def spec(name: str) -> str:
    """The path of bench-spec `name`."""
    return str(REPO / "bench-spec" / name)


@pytest.fixture(scope="session")
def ductbench_bin() -> Path:
    """The release binary (`DUCTBENCH_BIN`, else target/release/ductbench)."""
    p = Path(os.environ.get("DUCTBENCH_BIN", REPO / "target" / "release" / "ductbench"))
    if not p.is_file():
        pytest.fail(f"{p}: no ductbench binary (cargo build --release, or set DUCTBENCH_BIN)")
    return p


def run_cli(binary: Path, *args: str) -> subprocess.CompletedProcess:
    """Runs the binary in the repository root, capturing its output."""
    return subprocess.run(
        [str(binary), *args], cwd=REPO, capture_output=True, text=True, timeout=600
    )


def f6(x: float) -> str:
    """The CSVs' float format (`{:.6}`, `-0` as `0`, non-finite as nan/inf/-inf)."""
    if x != x:
        return "nan"
    if x in (float("inf"), float("-inf")):
        return "inf" if x > 0 else "-inf"
    s = f"{x:.6f}"
    if s.startswith("-") and set(s[1:]) <= {"0", "."}:
        s = s[1:]
    return s
