"""Drive the example OpenDRIVE roads with every MPC on both plants; print a Markdown table.

    OMP_NUM_THREADS=1 .venv/bin/python tools/opendrive_runs.py      # ~3 min, one run at a time

The table in docs/opendrive.md is this script's output (rcvsim.opendrive.runs).
"""

from __future__ import annotations

from rcvsim.opendrive.runs import DEVIATION_LIMIT_M, FEEL_LIMIT_PCT, opendrive_runs


def main() -> int:
    print("| scenario | plant | controller | status | max ε [m] | rms ε [m] | grade error [%] | bank error [%] | "
          "max grade [%] | max bank [%] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    ok = True

    def row(r):
        nonlocal ok
        f = r.feel
        ok &= (r.status == "completed" and r.max_deviation_m <= DEVIATION_LIMIT_M
               and f.max_grade_error_pct <= FEEL_LIMIT_PCT and f.max_bank_error_pct <= FEEL_LIMIT_PCT)
        print(f"| {r.scenario} | {r.plant} | {r.controller} | {r.status} | {r.max_deviation_m:.3f} | "
              f"{r.rms_deviation_m:.3f} | {f.max_grade_error_pct:.3f} | {f.max_bank_error_pct:.3f} | "
              f"{f.max_abs_grade_pct:.2f} | {f.max_abs_bank_pct:.2f} |", flush=True)

    opendrive_runs(progress=row)
    print(f"\nall within ε <= {DEVIATION_LIMIT_M} m and felt grade/bank within {FEEL_LIMIT_PCT} %: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
