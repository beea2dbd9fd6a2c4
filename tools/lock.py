"""The lock of tested versions (requirements/lock.txt): write it from a venv, or compare one with it.

`make lock` resolves pyproject.toml's ranges into a fresh venv (`make test-latest`), runs the
fast suite there, and only if it passes writes that venv's exact versions here; `make run` and
`make test` install with the lock as pip constraints (`pip install -c`), so a fresh clone gets
the versions the suite and the committed documents were run with.

Usage: python tools/lock.py write --python VENV_PYTHON [--out requirements/lock.txt]
       python tools/lock.py diff --python VENV_PYTHON [--lock requirements/lock.txt]
`diff` prints each package whose version in the venv differs from the lock (or is missing from
either), one a line, and exits 0: it names what changed before a test run, it judges nothing.
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_LOCK = ROOT / "requirements" / "lock.txt"


def installed(python: str) -> dict[str, str]:
    """{normalised name: version} of what the venv of `python` has, the project itself left out."""
    text = subprocess.run(
        [python, "-m", "pip", "freeze", "--all", "--exclude-editable"], check=True, capture_output=True, text=True
    ).stdout
    return parse(text)


def parse(text: str) -> dict[str, str]:
    """{normalised name: version} of a `name==version` list; comments and blank lines skipped."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "==" not in line:
            raise SystemExit(f"lock: not an exact pin: {line!r} (expected name==version)")
        name, version = line.split("==", 1)
        pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def header(python: str) -> str:
    version, platform = subprocess.run(
        [
            python,
            "-c",
            "import platform, sys; print(platform.python_version()); print(sys.platform, platform.machine())",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split("\n")[:2]
    today = datetime.date.today().isoformat()
    return (
        f"# Exact versions of every package the project installs (direct and transitive), used as\n"
        f"# pip constraints by `make run` and `make test`. Written by `make lock` (tools/lock.py)\n"
        f"# after the fast suite passed with them. Python {version}, {platform}, {today}.\n"
    )


def write(python: str, out: Path) -> None:
    pins = installed(python)
    out.parent.mkdir(parents=True, exist_ok=True)
    body = "".join(f"{name}=={version}\n" for name, version in sorted(pins.items()))
    tmp = out.with_suffix(".tmp")
    tmp.write_text(header(python) + body)
    tmp.replace(out)
    print(f"lock: wrote {len(pins)} pins to {out}")


def diff(python: str, lock: Path) -> None:
    locked, now = parse(lock.read_text()), installed(python)
    changed = [
        (name, locked.get(name, "-"), now.get(name, "-"))
        for name in sorted(set(locked) | set(now))
        if locked.get(name) != now.get(name)
    ]
    if not changed:
        print(f"lock: the newest allowed versions are the locked ones ({lock.name})")
    for name, was, is_now in changed:
        print(f"lock: {name} {was} -> {is_now}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("write", "diff"))
    parser.add_argument("--python", required=True, help="the Python of the venv to read")
    parser.add_argument("--out", "--lock", dest="lock", type=Path, default=DEFAULT_LOCK)
    args = parser.parse_args()
    if args.action == "write":
        write(args.python, args.lock)
    else:
        diff(args.python, args.lock)


if __name__ == "__main__":
    main()
