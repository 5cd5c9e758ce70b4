"""The module links the core's dependencies at the versions the root crate's goldens were made
with (a crate such as `parry3d` or `wide` at another version could change a number)."""

import re

from conftest import REPO


def versions(lock: str) -> dict[str, set[str]]:
    text = (REPO / lock).read_text()
    out: dict[str, set[str]] = {}
    for name, version in re.findall(r'name = "([^"]+)"\nversion = "([^"]+)"', text):
        out.setdefault(name, set()).add(version)
    return out


def test_shared_crates_are_at_the_root_lock_versions():
    root, py = versions("Cargo.lock"), versions("python/Cargo.lock")
    shared = set(root) & set(py) - {"ductbench"}
    assert {"parry3d", "wide", "libm", "rand_chacha"} <= shared
    # The root may hold more versions of a crate (its dev-dependencies); the module no other.
    differ = {n: (root[n], py[n]) for n in shared if not py[n] <= root[n]}
    assert not differ, f"python/Cargo.lock has versions Cargo.lock lacks: {differ}"
