"""Where a generated document's numbers come from: the command, the commit, the versions.

Every number-bearing document (docs/README.md lists them) has, below its title, the line
that `provenance_line` makes, and its JSON twin carries `provenance(...)` under "provenance", so a
reader can tell what to run to regenerate it and which code it describes. A commit marked
"+changes" was made from a work tree with uncommitted edits: regenerate from a clean checkout
(`make docs`) before committing such a document.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path

from rcvsim.util.locations import PROJECT_DIR

ROOT = PROJECT_DIR
# The packages whose versions can move the numbers (the physics, the solvers, the BLAS users).
VERSIONED_PACKAGES = ("mujoco", "numpy", "scipy", "osqp", "daqp", "numba")
PROVENANCE_PREFIX = "_Made by `"


# What a document generator writes, and so may differ from HEAD while `make docs` runs without
# the code it describes having changed.
GENERATED_PATHS = ("docs", "BENCHMARKS.md")


def commit() -> str:
    """HEAD's short hash, with "+changes" if tracked files other than the documents differ from
    it; "unknown" outside git."""
    excluded = [f":(exclude){path}" for path in GENERATED_PATHS]
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no",
                                "--", ".", *excluded], check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+changes" if dirty else "")


def package_versions(names=VERSIONED_PACKAGES) -> dict[str, str | None]:
    """{name: installed version, or None where the package is not installed}."""
    found: dict[str, str | None] = {}
    for name in names:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = None
    return found


def machine() -> str:
    """The processor's model name and core count ("x86_64" where /proc/cpuinfo says nothing).

    Part of the provenance because closed-loop numbers move with the CPU: OpenBLAS picks its
    kernel by processor, and a last-bit difference grows through a closed loop (docs/design.md).
    """
    model = platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def provenance(command: str) -> dict:
    """{"command", "commit", "date", "machine", "python", "versions"} of a document made by
    `command` now."""
    return {"command": command, "commit": commit(), "date": datetime.date.today().isoformat(),
            "machine": machine(), "python": platform.python_version(),
            "versions": {name: v for name, v in package_versions().items() if v is not None}}


def provenance_line(command: str) -> str:
    """The line a generated Markdown document starts with (below its title)."""
    p = provenance(command)
    versions = ", ".join(f"{name} {version}" for name, version in p["versions"].items())
    return (f"{PROVENANCE_PREFIX}{p['command']}` from commit {p['commit']} on {p['date']} "
            f"({p['machine']}; Python {p['python']}; {versions}). Regenerate with `make docs`; do not edit._")
