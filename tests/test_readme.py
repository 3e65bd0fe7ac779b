"""The README's promises: its test command is the one CI runs, and its tour shows real output."""

from __future__ import annotations

import io
import re
from pathlib import Path

from console.cli import main

ROOT = Path(__file__).parent.parent
README = (ROOT / "README.md").read_text()


def shell_blocks() -> list[str]:
    return re.findall(r"```sh\n(.*?)\n```", README, re.DOTALL)


def test_the_readme_has_exactly_two_setup_commands():
    blocks = shell_blocks()
    assert len(blocks) == 2 and all("\n" not in b for b in blocks)
    install, test = blocks
    assert "pip install ." in install and install.endswith("groundplan")   # opens the console
    assert "'.[test]'" in test and "pytest" in test


def test_ci_runs_the_readme_test_command_as_written():
    ci = (ROOT / ".ci" / "run").read_text()
    assert shell_blocks()[1] in ci.splitlines()


def test_the_tour_shows_what_the_commands_print(capsys):
    tour = re.findall(r"```console\n\$ \.venv/bin/groundplan (parse [^\n]+)\n(.*?)```", README,
                      re.DOTALL)
    summary = next((args, out) for args, out in tour if args == "parse engine/scene/worlds/office/domain.rmpl")
    out = io.StringIO()
    assert main(summary[0].split(), out=out) == 0
    assert out.getvalue() == summary[1]
