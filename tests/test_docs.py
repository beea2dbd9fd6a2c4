"""Documents cannot go stale unnoticed: every generated document names the command and the commit
it was made from (a commit of this history, from a clean tree), every link resolves, and nothing
cites a document the repository does not hold."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from rcvsim.util.provenance import PROVENANCE_PREFIX

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
GENERATED_MARKDOWN = ("reproduction.md", "real_vehicle_delays.md", "real_vehicle_delays_mujoco.md",
                      "recorded_tracks.md", "recorded_tracks_loggers.md", "recorded_conditioning.md",
                      "opendrive_runs.md", "estimation_table.md", "estimation_real_imu.md", "bench.md",
                      "identified_gap.md", "identify_roll_prediction.md", "identify/mujoco/report.md",
                      "four_wheel_steering.md", "studies/friction_map/outcomes.md",
                      *sorted(str(p.relative_to(DOCS)) for p in DOCS.glob("studies/*/summary.md")))
GENERATED_JSON = ("reproduction.json", "real_vehicle_delays.json", "real_vehicle_delays_mujoco.json",
                  "recorded_tracks.json", "recorded_tracks_loggers.json", "bench.json", "four_wheel_steering.json")
_LINE = re.compile(re.escape(PROVENANCE_PREFIX) + r"(?P<command>[^`]+)` from commit (?P<commit>\S+) on ")


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


def _in_history(commit: str) -> bool:
    """The commit is HEAD or an ancestor of it (taken as true in a shallow clone, which lacks them)."""
    if _git("rev-parse", "--is-shallow-repository").stdout.strip() == "true":
        return re.fullmatch(r"[0-9a-f]{7,40}", commit) is not None
    return _git("merge-base", "--is-ancestor", commit, "HEAD").returncode == 0


needs_git = pytest.mark.skipif(_git("rev-parse", "HEAD").returncode != 0, reason="not a git checkout")


@needs_git
@pytest.mark.parametrize("name", GENERATED_MARKDOWN)
def test_generated_markdown_names_its_command_and_a_clean_commit_of_this_history(name):
    head = (DOCS / name).read_text(encoding="utf-8").splitlines()[:6]
    found = [m for m in map(_LINE.match, head) if m]
    assert found, f"docs/{name}: no provenance line in its first lines (make docs writes one)"
    commit = found[0]["commit"]
    assert not commit.endswith("+changes"), f"docs/{name}: made from uncommitted changes ({commit})"
    assert _in_history(commit), f"docs/{name}: commit {commit} is not in this history"


def test_a_provenance_line_heads_a_generated_document_only():
    """A table pasted from a tool's output, its provenance line with it, claims `make docs`
    remakes it where nothing does (docs/identify.md carried one until stop 35)."""
    pasted = [f"{path.relative_to(ROOT)}:{number}" for path in _documents()
              for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
              if _LINE.match(line) and (number > 6 or str(path.relative_to(DOCS)) not in GENERATED_MARKDOWN
                                        if path.is_relative_to(DOCS) else True)]
    assert not pasted, f"provenance lines outside a generated document's head: {pasted}"


@needs_git
@pytest.mark.parametrize("name", GENERATED_JSON)
def test_generated_json_names_its_command_and_a_clean_commit_of_this_history(name):
    provenance = json.loads((DOCS / name).read_text(encoding="utf-8")).get("provenance")
    assert provenance and provenance["command"], f"docs/{name}: no provenance"
    assert not provenance["commit"].endswith("+changes") and _in_history(provenance["commit"]), \
        f"docs/{name}: commit {provenance['commit']} is not a clean commit of this history"


def _documents() -> list[Path]:
    return [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted(DOCS.rglob("*.md")),
            *sorted((ROOT / "scenarios").rglob("*.md"))]


@pytest.mark.parametrize("document", _documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(document):
    text = document.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        assert (document.parent / target.split("#")[0]).exists(), f"{document.name}: broken link {target}"


@needs_git
def test_no_file_cites_a_design_document_outside_the_repository():
    tracked = _git("ls-files").stdout.split()
    outside = "DESIGN" + ".md"   # the background notes the project started from, not in the repository
    citing = [name for name in tracked if (ROOT / name).is_file()
              and outside in (ROOT / name).read_text(encoding="utf-8", errors="ignore")]
    assert citing == []
    assert (DOCS / "design.md").is_file()


def test_a_document_being_regenerated_does_not_mark_the_commit_changed(tmp_path, monkeypatch):
    """make docs writes document after document; the ones written first must not make the later
    ones name "+changes": only the code can."""
    import rcvsim.util.provenance as provenance

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "table.md").write_text("old\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    monkeypatch.setattr(provenance, "ROOT", tmp_path)
    (tmp_path / "docs" / "table.md").write_text("new\n")
    assert not provenance.commit().endswith("+changes")
    (tmp_path / "code.py").write_text("x = 2\n")
    assert provenance.commit().endswith("+changes")


# ---- what the written documents cite exists ------------------------------------------------

_GENERATED = {*GENERATED_MARKDOWN, "bounds.md"}
WRITTEN = (ROOT / "README.md", *sorted(p for p in DOCS.glob("*.md") if p.name not in _GENERATED))
# A path into the repository: a file (with its extension) or a folder (with its slash). Globs
# (real_imu_*.yaml, uturn_sharpness_{bicycle,mujoco}.yaml) and placeholders (NAME.yaml) are
# patterns, not paths; rcvsim/PathFollowing-v0 (a Gymnasium id) has neither ending.
_CITED_PATH = re.compile(r"(?<![\w/.-])(?:rcvsim|mpc|tests|tools|assets|scenarios)/[\w./*{},-]*(?:\.\w+|/)")
_PLACEHOLDERS = ("NAME", "FILE")
_DOTTED = re.compile(r"(?<![\w./-])(?:rcvsim|mpc)(?:\.[A-Za-z_]\w*)+")


def _scenario_keys_accepted(section: str) -> tuple[str, ...]:
    """The keys a scenario accepts under section, as its refusal of an unknown key lists them."""
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.util.config import ScenarioError

    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=[f"{section}.not_a_key=1"])
    return tuple(key.strip() for key in str(info.value).partition("accepted: ")[2].split(","))


def _resolves(dotted: str) -> bool:
    """rcvsim.x.y / mpc.x.y names a module or an attribute of one."""
    import importlib

    parts = dotted.split(".")
    for stop in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:stop]))
        except ModuleNotFoundError:
            continue
        for name in parts[stop:]:
            if not hasattr(target, name):
                return False
            target = getattr(target, name)
        return True
    return False


@pytest.mark.parametrize("document", WRITTEN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_cited_source_path_exists(document):
    text = document.read_text(encoding="utf-8")
    missing = sorted({path for path in _CITED_PATH.findall(text)
                      if not any(c in path for c in "*{") and not any(p in path for p in _PLACEHOLDERS)
                      and not (ROOT / path).exists()})
    assert missing == [], f"{document.name} cites paths that do not exist: {', '.join(missing)}"


@pytest.mark.parametrize("document", WRITTEN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_cited_dotted_name_resolves(document):
    """rcvsim.x.y names a module or attribute; mpc.x is one of the package's or a scenario's
    `mpc:` key (mpc.hp, mpc.actuator_model, ...)."""
    mpc_keys = set(_scenario_keys_accepted("mpc"))
    text = document.read_text(encoding="utf-8")
    stale = sorted({name for name in _DOTTED.findall(text)
                    if not _resolves(name) and not (name.count(".") == 1 and name[4:] in mpc_keys)})
    assert stale == [], f"{document.name} cites names that resolve to nothing: {', '.join(stale)}"


# ---- docs/controllers.md: its option tables and defaults are the code's ---------------------

CONTROLLERS_PAGE = DOCS / "controllers.md"
_MINIMAL_SCENARIO = """\
name: minimal
path:
  segments: [{type: straight, length_m: 50.0}]
speed_mps: 5.0
"""
_MINIMAL_TUNINGS = """\
controllers:
  kinematic-2ws: {q: [1, 1, 1, 1], r: [1, 1], steer_rate_max_radps: 0.5}
  dynamic-2ws: {q: [1, 1, 1, 1, 1, 1], r: [1, 1], steer_rate_max_radps: 0.5}
  kinematic-4ws: {q: [1, 1, 1, 1], r: [1, 1, 1], steer_rate_max_radps: 0.5}
  dynamic-4ws: {q: [1, 1, 1, 1, 1, 1], r: [1, 1, 1], steer_rate_max_radps: 0.5}
"""


def _cells(line: str) -> list[str]:
    """A Markdown table row's cells (a \\| inside a cell is a character, not a border)."""
    return [cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def _page_rows(prefix: str) -> dict[str, list[str]]:
    """The rows of docs/controllers.md's tables whose first cell names keys under prefix, as
    {key: the row's other cells}."""
    rows = {}
    for line in CONTROLLERS_PAGE.read_text(encoding="utf-8").splitlines():
        cells = _cells(line)
        if line.startswith("|") and cells[0].startswith(f"`{prefix}"):
            for key in re.findall(r"`(?:" + re.escape(prefix) + r")?\.?([a-z_0-9]+)`", cells[0]):
                rows[key] = cells[1:]
    return rows


def _documented(cell: str):
    """A table cell's value: its first `literal` read as YAML, 'unset' as None."""
    import yaml

    if cell == "unset":
        return None
    literal = re.match(r"`([^`]+)`", cell)
    assert literal, f"docs/controllers.md: a default cell without a `value`: {cell!r}"
    return yaml.safe_load(literal.group(1))


def _plain(value):
    """Tuples as lists, for comparing with YAML."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _load(tmp_path, text: str):
    from rcvsim.inputs.scenario import load_scenario

    path = tmp_path / "minimal.yaml"
    path.write_text(text)
    return load_scenario(str(path))


def test_controllers_page_lists_every_option_a_scenario_accepts():
    assert set(_page_rows("mpc.")) == set(_scenario_keys_accepted("mpc"))
    assert set(_page_rows("controllers.<name>")) == set(_scenario_keys_accepted("controllers.dynamic-4ws"))
    assert set(_page_rows("baselines.")) == set(_scenario_keys_accepted("baselines"))


def test_controllers_page_defaults_are_the_codes(tmp_path):
    """What the page calls the default is what a scenario that does not set the key gets."""
    scenario = _load(tmp_path, _MINIMAL_SCENARIO + _MINIMAL_TUNINGS)
    for key, (default, _) in _page_rows("mpc.").items():
        for name, config in scenario.controllers.items():
            code = scenario.vehicle_model if key == "model" else getattr(config, key)
            assert _plain(code) == _documented(default), f"mpc.{key} of {name}: the code gives {code!r}"
    for key, (default, _) in _page_rows("baselines.").items():
        code = getattr(scenario.baselines, key)
        assert code == _documented(default), f"baselines.{key}: the code gives {code!r}"


def test_controllers_page_default_tunings_are_the_tuning_files(tmp_path):
    scenario = _load(tmp_path, _MINIMAL_SCENARIO)
    lines = CONTROLLERS_PAGE.read_text(encoding="utf-8").splitlines()
    header_at = next(i for i, line in enumerate(lines) if line.startswith("| controller |"))
    columns = [cell.strip("`") for cell in _cells(lines[header_at])]
    checked = set()
    for line in lines[header_at + 2:]:
        if not line.startswith("|"):
            break
        cells = _cells(line)
        config = scenario.controllers[cells[0]]
        for column, cell in zip(columns[1:], cells[1:]):
            if column.startswith("schedule"):
                code = None if config.schedule is None else [b.speed_mps for b in config.schedule.breakpoints]
            else:
                code = _plain(getattr(config, column))
            assert code == _documented(cell), f"{cells[0]} {column}: the code gives {code!r}"
        checked.add(cells[0])
    assert checked == set(scenario.controllers)


def test_every_document_is_listed_in_the_docs_index():
    index = (DOCS / "README.md").read_text(encoding="utf-8")
    unlisted = [p.name for p in sorted(DOCS.glob("*.md")) if p.name != "README.md" and p.name not in index]
    assert unlisted == [], f"docs/README.md does not list {', '.join(unlisted)}"
