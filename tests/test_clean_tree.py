"""The check that the test session leaves the git work tree as it found it (conftest's
``clean_work_tree``): it sees every kind of path a test could leave, it skips only the
expected caches, and it is armed whenever the tests run in a checkout."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import worktree
from conftest import TREE_BEFORE

REPO = Path(__file__).resolve().parents[1]

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path):
    """A checkout with a tracked file, an ignore list like the project's and a commit."""
    root = tmp_path / "repo"
    root.mkdir()
    _git(root, "init", "-q")
    (root / "tracked.py").write_text("x = 1\n")
    (root / "renamed.py").write_text("y = 2\n")
    (root / ".gitignore").write_text(
        "__pycache__/\n*.egg-info/\n.pytest_cache/\nreports/*\n!reports/.gitkeep\nreport.log\n"
    )
    (root / "reports").mkdir()
    (root / "reports" / ".gitkeep").write_text("")
    _git(root, "add", "-A")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "init")
    return root


@needs_git
def test_new_paths_of_every_kind_are_found_and_caches_are_not(repo):
    before = worktree.tree_state(repo)
    assert worktree.new_entries(before, worktree.tree_state(repo)) == []
    (repo / "reports" / "single" / "runs" / "job").mkdir(parents=True)  # ignored
    (repo / "reports" / "single" / "runs" / "job" / "record.json").write_text("{}")
    (repo / "report.log").write_text("log\n")  # ignored
    (repo / "plan.npz").write_bytes(b"\0")  # untracked
    (repo / "reports" / "single" / "scenario.yaml").write_text("x: 1\n")  # ignored: any kind
    (repo / "tracked.py").write_text("x = 2\n")  # a tracked file changed: a person's
    (repo / "new_module.py").write_text("z = 3\n")  # an untracked source: a person's
    _git(repo, "mv", "renamed.py", "moved.py")  # a rename (two paths in -z output)
    for cache in ("__pycache__/m.cpython-311.pyc", ".pytest_cache/v/x", "pkg.egg-info/PKG"):
        (repo / cache).parent.mkdir(parents=True, exist_ok=True)
        (repo / cache).write_text("cache")
    found = worktree.new_entries(before, worktree.tree_state(repo))
    assert found == [
        "!! report.log",
        "!! reports/single/runs/job/record.json",
        "!! reports/single/scenario.yaml",
        "?? plan.npz",
    ], f"new entries: {found}"


@needs_git
def test_a_path_there_before_the_session_is_not_blamed_on_it(repo):
    (repo / "report.log").write_text("someone else's\n")
    before = worktree.tree_state(repo)
    (repo / "figure.png").write_bytes(b"png")
    found = worktree.new_entries(before, worktree.tree_state(repo))
    assert found == ["?? figure.png"], f"new entries: {found}"


@needs_git
def test_outside_a_checkout_there_is_nothing_to_check(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    (tmp_path / "plain").mkdir()
    assert worktree.git_root(tmp_path / "plain") is None


@needs_git
def test_a_git_that_fails_is_an_error_not_a_clean_tree(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    with pytest.raises(subprocess.CalledProcessError):
        worktree.tree_state(tmp_path)


@needs_git
def test_the_session_check_is_armed_in_this_checkout(request):
    """In a checkout the session fixture is active and has the state to compare with."""
    if worktree.git_root(REPO) is None:
        pytest.skip("the tests do not run in a git checkout")
    assert "clean_work_tree" in request.fixturenames, "the session check is not autouse"
    root, before = request.config.stash[TREE_BEFORE]
    assert root == worktree.git_root(REPO), f"the check watches {root}, not {REPO}"
    assert isinstance(before, set), f"no work-tree state recorded at session start: {before}"


@needs_git
def test_in_ci_an_untracked_source_counts_too(repo):
    """CI's clone is edited by nobody: a test that writes a YAML or a script into it is
    caught there, where a developer's checkout lets new sources pass."""
    before = worktree.tree_state(repo, authored_ok=False)
    (repo / "written.yaml").write_text("x: 1\n")
    assert worktree.new_entries(before, worktree.tree_state(repo)) == []
    found = worktree.new_entries(before, worktree.tree_state(repo, authored_ok=False))
    assert found == ["?? written.yaml"], f"new entries: {found}"
