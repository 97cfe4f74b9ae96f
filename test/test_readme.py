"""The README stays a user's guide: short, its links and anchors resolve, no lab-log phrases, its
first two commands are the documented ones, and its live-retune snippet works on a controller."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
README = REPO_ROOT / "README.md"
MAX_README_LINES = 250
FIRST_COMMANDS = [
    "./tools/setup.sh && ./tools/env.sh circhyd run --engine ros --controller afsmc --duration 40 --output runs/afsmc",
    "./tools/setup.sh && ./tools/env.sh python -m pytest -q",
]
#: Phrases of a lab log, not of a user's guide: a figure stands with its command and machine.
LAB_LOG = re.compile(r"commit [0-9a-f]{7}|this round|an hour earlier|earlier rounds?|previous round|round after",
                     re.IGNORECASE)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _markdown_files() -> list[Path]:
    return [README, *sorted((REPO_ROOT / "docs").glob("*.md"))]


def _code_blocks(text: str) -> list[tuple[str, str]]:
    return re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    return {_anchor(m) for m in re.findall(r"^#+ (.+)$", path.read_text(), flags=re.MULTILINE)}


def test_readme_is_at_most_250_lines():
    lines = README.read_text().count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines; move details to docs/"


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda p: p.name)
def test_every_relative_link_and_anchor_resolves(path):
    broken = []
    for target in LINK.findall(path.read_text()):
        if re.match(r"[a-z]+://", target):
            continue
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.exists():
            broken.append(target)
        elif anchor and linked.suffix == ".md" and anchor not in _anchors(linked):
            broken.append(target)
    assert not broken, f"{path.name}: links that do not resolve: {broken}"


def test_readme_links_the_docs():
    links = {t.partition("#")[0] for t in LINK.findall(README.read_text())}
    for doc in ("docs/model.md", "docs/benchmarks.md", "docs/faults.md"):
        assert doc in links


def test_no_lab_log_phrases_in_the_readme_docs_or_docstrings():
    files = _markdown_files() + sorted((REPO_ROOT / "circhyd_ros").rglob("*.py"))
    found = [f"{p.relative_to(REPO_ROOT)}:{n}: {line.strip()}" for p in files
             for n, line in enumerate(p.read_text().splitlines(), 1) if LAB_LOG.search(line)]
    assert not found, "\n".join(found)


def test_the_first_two_commands_run_the_experiment_and_the_tests():
    commands = [body.strip() for lang, body in _code_blocks(README.read_text()) if lang == "bash"][:2]
    assert commands == FIRST_COMMANDS


@pytest.mark.ros
def test_the_live_retune_snippet_sets_a_gain_on_a_running_controller(tmp_path):
    [snippet] = [body for lang, body in _code_blocks(README.read_text()) if lang == "python"]
    assert 'Parameter("afsmc.c1", value=37400.0)' in snippet
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])),
               PYTHONUNBUFFERED="1")
    controller = subprocess.Popen([sys.executable, "-m", "circhyd_ros.ros.controller_node"], cwd=REPO_ROOT,
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        script = tmp_path / "retune.py"
        script.write_text(snippet)
        deadline = time.monotonic() + 30.0
        while True:             # the snippet waits 5 s for the services; a loaded machine may need more
            done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True,
                                  text=True, timeout=60)
            if "successful=True" in done.stdout or time.monotonic() > deadline:
                break
        assert done.returncode == 0, done.stderr
        assert "SetParametersResult(successful=True, reason='')" in done.stdout, done.stdout + done.stderr
    finally:
        controller.send_signal(2)
        log, _ = controller.communicate(timeout=30)
    from circhyd_ros.core.control.afsmc import AfsmcParameters

    assert f"parameter afsmc.c1: {AfsmcParameters().c1} -> 37400.0" in log, log
