"""Claim 5 and Table 4.4 with the delays of a real car: latency, dead time and horizons.

Runs the real-vehicle scenarios rcv_track_10kph and rcv_track_15kph (K2WS, Ts 0.05 s, the
thesis's Q, R and rate limit, sensor noise of Table 4.1) at Hp 5 (the thesis's, Hc 4) and at
longer horizons (Hc = Hp - 1) for a sweep of sensor latency and for one stated car (GNSS
latency 0.1 s + CAN/actuator dead time 0.05 s), with and without delay compensation, and
writes OUT.json and OUT.md (default docs/real_vehicle_delays).

Measured over the run after the start-up approach (path s >= WINDOW_START_M: past the first
bend, which the 3 m approach takes at both speeds) to the end:
  eps      max deviation (the thesis's ε of Table 4.4 leaves out the approach too);
  osc      the largest sinusoid of the steering error δf - δf_ref in 0.1-2 Hz, mrad, and its
           frequency (rcvsim.review.oscillation): a loop near instability oscillates there, while the
           sensor-noise chatter is broadband;
  rate     rms δf rate, rad/s (mostly that chatter);
  ay       max |true ay| over the whole run (Table 4.4's ay covers the entire test).

Usage: python tools/real_vehicle_delays.py [--plant bicycle|mujoco] [--out PATH_WITHOUT_SUFFIX]
       [--hp 5 10 20] [--quick]
--quick runs only Hp 5 and 20 with no delay and the stated car (for MuJoCo, which is slower).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate
from rcvsim.review.oscillation import dominant_oscillation
from rcvsim.util.files import write_json_atomic, write_text_atomic
from rcvsim.util.provenance import provenance, provenance_line

REPO = Path(__file__).resolve().parent.parent

SCENARIOS = {"10 kph": "rcv_track_10kph", "15 kph": "rcv_track_15kph"}
THESIS_EPS_M = {"10 kph": 0.50, "15 kph": 1.20}  # Table 4.4
THESIS_AY_MPS2 = {"10 kph": 1.02, "15 kph": 2.75}
WINDOW_START_M = 50.0
BAND_HZ = (0.1, 2.0)


@dataclasses.dataclass(frozen=True)
class Delay:
    label: str
    latency_s: float
    actuation_delay_s: float = 0.0
    compensation: str = "none"

    def overrides(self) -> list[str]:
        return [
            f"noise.latency_s={self.latency_s}",
            f"noise.actuation_delay_s={self.actuation_delay_s}",
            f"mpc.delay_compensation={self.compensation}",
        ]


SWEEP = tuple(Delay(f"latency {latency:.2f} s", latency) for latency in (0.0, 0.05, 0.1, 0.15, 0.17, 0.2))
# The stated car: RTK GNSS output ~0.1 s late (mid of 0.05-0.2 s), steering command over CAN to
# the corner actuator ~0.05 s (mid of 0.02-0.1 s).
CAR = Delay("car: GNSS 0.10 + actuator 0.05 s", 0.1, 0.05)
CAR_COMPENSATED = Delay("car, compensated", 0.1, 0.05, "predict")
DELAYS = SWEEP + (CAR, CAR_COMPENSATED)
QUICK_DELAYS = (SWEEP[0], CAR, CAR_COMPENSATED)


def measure(*, speed: str, hp: int, delay: Delay, plant: str) -> dict:
    scenario = load_scenario(SCENARIOS[speed], overrides=[f"mpc.hp={hp}", f"mpc.hc={hp - 1}", *delay.overrides()])
    result = simulate(scenario=scenario, controller="kinematic-2ws", plant=plant)
    trace, ts_s = result.trace, scenario.controller_config("kinematic-2ws").ts_s
    window = trace.column("path_s_m") >= WINDOW_START_M
    steer = trace.column("cmd_steer_front_rad")
    row = {
        "speed": speed,
        "hp": hp,
        "delay": delay.label,
        "latency_s": delay.latency_s,
        "actuation_delay_s": delay.actuation_delay_s,
        "compensation": delay.compensation,
        "plant": plant,
        "status": result.status,
        "max_abs_ay_mps2": result.metrics["max_abs_ay_mps2"],
    }
    if np.count_nonzero(window) < 2:
        return {
            **row,
            "eps_m": float("nan"),
            "osc_mrad": float("nan"),
            "osc_hz": float("nan"),
            "rms_steer_rate_radps": float("nan"),
        }
    error = steer[window] - trace.column("ref_steer_front_rad")[window]
    freq, amplitude = dominant_oscillation(error, ts_s=ts_s, band_hz=BAND_HZ)
    return {
        **row,
        "eps_m": float(np.max(trace.column("deviation_m")[window])),
        "osc_mrad": 1e3 * amplitude,
        "osc_hz": freq,
        "rms_steer_rate_radps": float(np.sqrt(np.mean((np.diff(steer[window]) / ts_s) ** 2))),
    }


def command_for(plant: str) -> str:
    """The command that writes this plant's document (docs/real_vehicle_delays[_PLANT])."""
    return "python tools/real_vehicle_delays.py" + ("" if plant == "bicycle" else f" --plant {plant}")


def render(rows: list[dict], *, plant: str) -> str:
    by = {(r["speed"], r["hp"], r["delay"]): r for r in rows}
    hps = sorted({r["hp"] for r in rows})
    delays = [d for d in DELAYS if any(r["delay"] == d.label for r in rows)]
    lines = [
        f"# Real-vehicle scenarios with delays ({plant} plant)",
        "",
        provenance_line(command_for(plant)),
        "",
        "K2WS, Ts 0.05 s, Hc = Hp - 1, "
        "Table 4.1 noise, start 3 m off the path. Measured from path s >= "
        f"{WINDOW_START_M:g} m (after the approach): ε max deviation [m], osc the largest 0.1-2 Hz "
        "sinusoid of δf - δf_ref [mrad] at [Hz], rate rms δf rate [rad/s]; ay max |true ay| of the "
        "whole run [m/s²]; ratio = ε 15 kph / ε 10 kph (Table 4.4: 1.20 / 0.50 = 2.4). "
        "Statuses other than completed are in bold.",
        "",
        "| delay | Hp | 10 kph: ε, osc, rate, ay | 15 kph: ε, osc, rate, ay | ratio |",
        "| --- | --- | --- | --- | --- |",
    ]
    for delay in delays:
        for hp in hps:
            cells, eps = [], {}
            for speed in SCENARIOS:
                r = by.get((speed, hp, delay.label))
                if r is None:
                    cells.append("—")
                    continue
                eps[speed] = r["eps_m"]
                text = (
                    f"{r['eps_m']:.2f}, {r['osc_mrad']:.0f} @ {r['osc_hz']:.2f}, "
                    f"{r['rms_steer_rate_radps']:.2f}, {r['max_abs_ay_mps2']:.2f}"
                )
                if r["status"] != "completed":
                    text += f" **{r['status']}**"
                cells.append(text)
            ratio = eps["15 kph"] / eps["10 kph"] if len(eps) == 2 else float("nan")
            lines.append(f"| {delay.label} | {hp} | " + " | ".join(cells) + f" | {ratio:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plant", default="bicycle", choices=("bicycle", "mujoco"))
    parser.add_argument(
        "--out", type=Path, default=None, help="path without suffix (default docs/real_vehicle_delays[_PLANT])"
    )
    parser.add_argument("--hp", type=int, nargs="+", default=[5, 10, 20])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    out = args.out or REPO / "docs" / ("real_vehicle_delays" + ("" if args.plant == "bicycle" else f"_{args.plant}"))
    hps = [5, 20] if args.quick else args.hp
    rows = []
    for delay in QUICK_DELAYS if args.quick else DELAYS:
        for hp in hps:
            for speed in SCENARIOS:
                row = measure(speed=speed, hp=hp, delay=delay, plant=args.plant)
                rows.append(row)
                print(
                    f"{delay.label:34s} Hp {hp:2d} {speed}: {row['status']:9s} ε {row['eps_m']:.2f} m, "
                    f"osc {row['osc_mrad']:.0f} mrad @ {row['osc_hz']:.2f} Hz, "
                    f"rate {row['rms_steer_rate_radps']:.2f}, "
                    f"ay {row['max_abs_ay_mps2']:.2f}",
                    flush=True,
                )
    write_json_atomic(out.with_suffix(".json"), {"provenance": provenance(command_for(args.plant)), "rows": rows})
    write_text_atomic(out.with_suffix(".md"), render(rows, plant=args.plant))
    print(f"wrote {out}.json and {out}.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
