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
                      "identified_gap.md", "identify/mujoco/report.md", "four_wheel_steering.md",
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
