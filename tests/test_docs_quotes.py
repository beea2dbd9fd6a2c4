"""docs/reproduction_notes.md is written by hand and quotes figures of the generated tables
(reproduction.json, real_vehicle_delays.json, real_vehicle_delays_mujoco.json). When `make docs`
remakes a table and its cells move, a note still quoting the old figures goes stale unnoticed
(stop 37 found eight). Each quote below is a phrase the notes hold verbatim (whitespace aside)
with its figures in braces, and the cells they are read from, in order: the phrase must be in
the notes, and each figure must be its cell rounded to the digits quoted. A moved cell fails
here, naming the phrase, the cell and the table's value; the notes are then corrected (or the
figure given the commit it was measured at and its quote dropped)."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
NOTES = "reproduction_notes.md"
_FIGURE = re.compile(r"\{([0-9]+(?:\.[0-9]+)?)\}")


@dataclass(frozen=True)
class Cell:
    """One cell of a generated table: the row whose fields equal `where`, its `field`; field
    "ratio" is the delays tables' ratio column, ε 15 kph / ε 10 kph of the rows `where` picks."""

    table: str
    where: tuple[tuple[str, object], ...]
    field: str


@dataclass(frozen=True)
class Quote:
    phrase: str
    cells: tuple[Cell, ...]


def _delays(*, plant: str, delay: str, hp: int, speed: str | None, field: str) -> Cell:
    table = "real_vehicle_delays.json" if plant == "bicycle" else "real_vehicle_delays_mujoco.json"
    where = (("delay", delay), ("hp", hp)) + ((("speed", speed),) if speed else ())
    return Cell(table=table, where=where, field=field)


def _thesis(*, test: str, controller: str, field: str) -> Cell:
    where = (("test", test), ("controller", controller), ("plant", "bicycle"))
    return Cell(table="reproduction.json", where=where, field=field)


def _latency(seconds: float) -> str:
    return f"latency {seconds:.2f} s"


CAR, COMPENSATED = "car: GNSS 0.10 + actuator 0.05 s", "car, compensated"


def _hp5_15kph(*, plant: str, delay: str, field: str = "eps_m") -> Cell:
    return _delays(plant=plant, delay=delay, hp=5, speed="15 kph", field=field)


QUOTES = (
    Quote("(dynamic 2WS ε {0.312} m against 0.30, v̇y {1.33} against 1.34; dynamic 4WS {0.240} against 0.26, "
          "{1.27} against 1.32)",
          tuple(_thesis(test="uturn_search", controller=c, field=f) for c in ("dynamic-2ws", "dynamic-4ws")
                for f in ("thesis_p_max_deviation_m", "thesis_p_max_abs_vy_dot_mps2"))),
    Quote("(2WS {0.250} m against 0.25, 4WS {0.216} against 0.26) the kinematic MPCs' v̇y is 10-18 % lower "
          "(2WS {1.31} against 1.46, 4WS {1.21} against 1.47)",
          tuple(_thesis(test="uturn_search", controller=c, field=f)
                for f in ("thesis_p_max_deviation_m", "thesis_p_max_abs_vy_dot_mps2")
                for c in ("kinematic-2ws", "kinematic-4ws"))),
    Quote("The kinematic 2WS MPC passes up to p {0.48}, R {17.28} m",
          (_thesis(test="uturn_search", controller="kinematic-2ws", field="steer_fraction"),
           _thesis(test="uturn_search", controller="kinematic-2ws", field="radius_m"))),
    Quote("from rcvsim's {1.31} (the table at the thesis's p)",
          (_thesis(test="uturn_search", controller="kinematic-2ws", field="thesis_p_max_abs_vy_dot_mps2"),)),
    Quote("for 2WS (kinematic ε {0.262} m, the dynamic MPC off the road) and for 4WS ({0.111} against {0.169} m)",
          tuple(_thesis(test="sturn_noisy", controller=c, field="max_deviation_m")
                for c in ("kinematic-2ws", "kinematic-4ws", "dynamic-4ws"))),
    Quote("Without delay Hp 5 does not oscillate ({11} and {15} mrad at 15 kph on the bicycle and MuJoCo plants)",
          tuple(_hp5_15kph(plant=p, delay=_latency(0), field="osc_mrad") for p in ("bicycle", "mujoco"))),
    Quote("between 0.15 s (ε {0.23} m) and 0.17 s of latency (ε {1.86} m, {268} mrad at {0.22} Hz",
          (_hp5_15kph(plant="bicycle", delay=_latency(0.15)), _hp5_15kph(plant="bicycle", delay=_latency(0.17)),
           _hp5_15kph(plant="bicycle", delay=_latency(0.17), field="osc_mrad"),
           _hp5_15kph(plant="bicycle", delay=_latency(0.17), field="osc_hz"))),
    Quote("On MuJoCo the threshold lies between 0.17 s (ε {0.19} m) and 0.20 s ({1.70} m, {254} mrad)",
          (_hp5_15kph(plant="mujoco", delay=_latency(0.17)), _hp5_15kph(plant="mujoco", delay=_latency(0.20)),
           _hp5_15kph(plant="mujoco", delay=_latency(0.20), field="osc_mrad"))),
    Quote("Hp 5 does not oscillate on either plant (ε {0.09} / {0.15} m at 15 kph)",
          tuple(_hp5_15kph(plant=p, delay=CAR) for p in ("bicycle", "mujoco"))),
    Quote("at 15 kph Hp 10 from 0.05 s (ε {0.98} m, {215} mrad), Hp 20 growing from 0.05 s ({103} mrad at 0.05 s, "
          "{156} at 0.10 s, against {53} without delay; Hp 5: {12} and {17})",
          (_delays(plant="bicycle", delay=_latency(0.05), hp=10, speed="15 kph", field="eps_m"),
           _delays(plant="bicycle", delay=_latency(0.05), hp=10, speed="15 kph", field="osc_mrad"),
           *(_delays(plant="bicycle", delay=_latency(s), hp=20, speed="15 kph", field="osc_mrad")
             for s in (0.05, 0.10, 0)),
           *(_hp5_15kph(plant="bicycle", delay=_latency(s), field="osc_mrad") for s in (0.05, 0.10)))),
    Quote("both already without delay (ε {0.83} and {0.36} m, {183} and {154} mrad; Hp 5 {0.10} m, {15} mrad)",
          (*(_delays(plant="mujoco", delay=_latency(0), hp=hp, speed="15 kph", field=f)
             for f in ("eps_m", "osc_mrad") for hp in (10, 20)),
           _hp5_15kph(plant="mujoco", delay=_latency(0)),
           _hp5_15kph(plant="mujoco", delay=_latency(0), field="osc_mrad"))),
    Quote("which the current table gives as {156} and {238})",
          tuple(_delays(plant="bicycle", delay=_latency(s), hp=20, speed="15 kph", field="osc_mrad")
                for s in (0.10, 0.15))),
    Quote("with the stated car Hp 20 goes from ε {0.92} to {0.16} m on the bicycle plant and from {1.50} to {0.55} m "
          "on MuJoCo",
          tuple(_delays(plant=p, delay=d, hp=20, speed="15 kph", field="eps_m")
                for p in ("bicycle", "mujoco") for d in (CAR, COMPENSATED))),
    Quote("At Hp 5 the ratio goes from {1.0} (no delay) through {1.2} (0.10 s) and {3.45} (0.15 s) to {26} (0.17 s)",
          tuple(_delays(plant="bicycle", delay=_latency(s), hp=5, speed=None, field="ratio")
                for s in (0, 0.10, 0.15, 0.17))),
    Quote("as the 15 kph ε grows from {0.08} to ~{0.2} m",
          tuple(_hp5_15kph(plant="bicycle", delay=_latency(s)) for s in (0.10, 0.15))),
    Quote("(bicycle {0.31} / {0.88} m at 0.15 s, ratio {2.8}; MuJoCo {0.50} / {1.28} m, {2.6})",
          tuple(_delays(plant=p, delay=_latency(0.15), hp=20, speed=s, field=f) for p in ("bicycle", "mujoco")
                for s, f in (("10 kph", "eps_m"), ("15 kph", "eps_m"), (None, "ratio")))),
    Quote("max |true ay| is {1.20} / {2.73} m/s² (bicycle) and {0.99} / {2.35} (MuJoCo) against Table 4.4's "
          "1.02 / 2.75; the noise chatter sets it in every row (without delay {1.14} / {2.02} and {1.00} / {1.78})",
          tuple(_delays(plant=p, delay=d, hp=5, speed=s, field="max_abs_ay_mps2") for d in (CAR, _latency(0))
                for p in ("bicycle", "mujoco") for s in ("10 kph", "15 kph"))),
)


def _rows(*, tables: dict, cell: Cell) -> list[dict]:
    return [row for row in tables[cell.table]["rows"] if all(row.get(k) == v for k, v in cell.where)]


def _value(*, tables: dict, cell: Cell) -> float:
    rows = _rows(tables=tables, cell=cell)
    if cell.field == "ratio":
        eps = {row["speed"]: row["eps_m"] for row in rows}
        assert sorted(eps) == ["10 kph", "15 kph"] and len(rows) == 2, f"{cell}: not one row at each speed"
        return eps["15 kph"] / eps["10 kph"]
    assert len(rows) == 1, f"{cell}: {len(rows)} rows match, not one"
    return rows[0][cell.field]


def _mismatches(*, quote: Quote, tables: dict) -> list[str]:
    """The quote's figures that are not their cells rounded to the digits quoted (half a unit of
    the last quoted digit either way; 1e-12 more for the binary rounding of the bound itself)."""
    figures = _FIGURE.findall(quote.phrase)
    assert len(figures) == len(quote.cells), f"{quote.phrase!r}: {len(figures)} figures, {len(quote.cells)} cells"
    wrong = []
    for figure, cell in zip(figures, quote.cells, strict=True):
        value = _value(tables=tables, cell=cell)
        digits = len(figure.partition(".")[2])
        if abs(value - float(figure)) > 0.5 * 10.0 ** -digits + 1e-12:
            wrong.append(f"{figure} for {cell.table} {dict(cell.where)} {cell.field}: the table gives {value:.4g}")
    return wrong


def _flat(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def tables() -> dict:
    names = {cell.table for quote in QUOTES for cell in quote.cells}
    return {name: json.loads((DOCS / name).read_text(encoding="utf-8")) for name in names}


@pytest.mark.parametrize("quote", QUOTES, ids=lambda q: _FIGURE.sub(r"\1", q.phrase)[:60])
def test_each_figure_the_notes_quote_is_its_cell_in_the_generated_table(quote, tables):
    notes = _flat((DOCS / NOTES).read_text(encoding="utf-8"))
    assert _flat(_FIGURE.sub(r"\1", quote.phrase)) in notes, f"{NOTES} no longer says {quote.phrase!r}"
    assert _mismatches(quote=quote, tables=tables) == [], f"{NOTES}: {quote.phrase!r}"


def test_every_table_the_notes_quote_has_quotes_here():
    assert {cell.table for quote in QUOTES for cell in quote.cells} == {
        "reproduction.json", "real_vehicle_delays.json", "real_vehicle_delays_mujoco.json"}


def test_a_moved_cell_is_caught(tables):
    """A cell moved by one unit of the quoted digit fails the check: the check can fail."""
    quote = next(q for q in QUOTES if "{0.36}" in q.phrase)
    moved = json.loads(json.dumps(tables))
    cell = quote.cells[1]
    next(iter(_rows(tables=moved, cell=cell)))[cell.field] -= 0.01
    assert _mismatches(quote=quote, tables=tables) == []
    assert len(_mismatches(quote=quote, tables=moved)) == 1
