"""Drive the example OpenDRIVE roads with every MPC on both plants; write docs/opendrive_runs.md.

    OMP_NUM_THREADS=1 .venv/bin/python tools/opendrive_runs.py [--out docs/opendrive_runs.md]

~3 min, one run at a time (rcvsim.studies.opendrive_runs); docs/opendrive.md says what the columns are.
Exits 1 when a run misses the limits below.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rcvsim.studies.opendrive_runs import DEVIATION_LIMIT_M, FEEL_LIMIT_PCT, opendrive_runs
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance_line

ROOT = Path(__file__).resolve().parents[1]
COMMAND = "python tools/opendrive_runs.py"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "opendrive_runs.md")
    parser.add_argument(
        "--check",
        action="store_true",
        help="exit 1 when a run misses its acceptance (without it the document records the "
        "misses and the command succeeds, so `make docs` regenerates every document)",
    )
    args = parser.parse_args()
    lines = [
        "| scenario | plant | controller | status | max ε [m] | rms ε [m] | grade error [%] | "
        "bank error [%] | max grade [%] | max bank [%] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    runs = []

    def row(r):
        f = r.feel
        runs.append(r)
        lines.append(
            f"| {r.scenario} | {r.plant} | {r.controller} | {r.status} | {r.max_deviation_m:.3f} | "
            f"{r.rms_deviation_m:.3f} | {f.max_grade_error_pct:.3f} | {f.max_bank_error_pct:.3f} | "
            f"{f.max_abs_grade_pct:.2f} | {f.max_abs_bank_pct:.2f} |"
        )
        print(lines[-1], flush=True)

    opendrive_runs(progress=row)
    held = [
        r
        for r in runs
        if r.status == "completed"
        and r.max_deviation_m <= DEVIATION_LIMIT_M
        and r.feel.max_grade_error_pct <= FEEL_LIMIT_PCT
        and r.feel.max_bank_error_pct <= FEEL_LIMIT_PCT
    ]
    summary = (
        f"{len(held)} of {len(runs)} runs complete within ε ≤ {DEVIATION_LIMIT_M} m with the felt grade "
        f"and bank within {FEEL_LIMIT_PCT} %; largest deviation "
        f"{max(r.max_deviation_m for r in runs):.3f} m, largest felt-grade error "
        f"{max(r.feel.max_grade_error_pct for r in runs):.2f} %, felt-bank error "
        f"{max(r.feel.max_bank_error_pct for r in runs):.2f} %."
    )
    text = [
        "# Every MPC on the example OpenDRIVE roads",
        "",
        provenance_line(COMMAND),
        "",
        "What the columns mean and how the felt grade and bank are measured: docs/opendrive.md.",
        "",
        *lines,
        "",
        summary,
        "",
    ]
    write_text_atomic(args.out, "\n".join(text))
    print(f"wrote {args.out}: {summary}")
    return 1 if args.check and len(held) < len(runs) else 0


if __name__ == "__main__":
    raise SystemExit(main())
