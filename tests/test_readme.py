"""The README's promises: its test command is the one CI runs, its tour shows real output, and
every console line of the tour works where it stands."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pytest

from console.cli import main
from console.commands import Console, OutcomeKind, numbered_commands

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


def tour_commands() -> list[tuple[int, str]]:
    """The console lines of the README's tour (its ```text blocks), in order, each with the
    README line it starts on; a multi-line RMPL form is one command."""
    start = README.index("## A short tour of the console")
    end = README.index("\n## ", start + 1)
    commands = []
    for block in re.finditer(r"```text\n(.*?)\n```", README[start:end], re.DOTALL):
        first = README.count("\n", 0, start + block.start(1)) + 1
        commands += [(first + offset - 1, text)
                     for offset, text in numbered_commands(block.group(1).splitlines())]
    return commands


def test_the_tour_names_its_lines_in_an_order_that_works():
    texts = [text for _, text in tour_commands()]
    assert texts.index("step") < texts.index("explain")   # the issue 20 order: step has a model
    assert texts[0] == "plants in hallway?" and "export my-first-mission" in texts


@pytest.mark.slow
def test_every_tour_line_works_where_it_stands(tmp_path):
    """Followed literally on the office, no line of the tour answers an error: each runs
    through the console as the REPL runs it, in the tour's order, on one session."""
    console = Console(world="office", runs=tmp_path / "runs", base=tmp_path)
    for line, text in tour_commands():
        outcome = console.run(text)
        assert outcome.kind in (OutcomeKind.OK, OutcomeKind.INFEASIBLE), \
            f"README.md:{line}: {text!r} answers\n{outcome.text}"
        if text.startswith('["robot"') and "(0,30)" in text:
            assert outcome.kind is OutcomeKind.INFEASIBLE   # the tour's deadline no plan meets
        elif text == "explain":
            assert "relax" in outcome.text
    assert (tmp_path / "my-first-mission" / "main.rmpl").is_file()
