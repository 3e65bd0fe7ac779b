"""The command line's progress line: on stderr when stderr is a terminal (a real pseudo-terminal,
python's pty), never when it is a pipe, and never on stdout, whose result stays as it was."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys

import pytest

MISSION = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'


def _mission(world, out, stderr) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "console.cli", "mission", MISSION, "--world", str(world),
         "--out", str(out), "--until", "model"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=stderr,
        env=dict(os.environ, COLUMNS="100"), close_fds=True)


def _read_all(fd: int, process: subprocess.Popen) -> bytes:
    """What the child wrote to the terminal, until it has left and the terminal is drained."""
    seen = b""
    while True:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(fd, 65536)
            except OSError:   # the child's side closed
                break
            if not chunk:
                break
            seen += chunk
        elif process.poll() is not None:
            break
    return seen


@pytest.mark.slow
def test_a_terminal_sees_the_stages_and_a_pipe_sees_none(coarse_office_file, tmp_path):
    parent, child = pty.openpty()
    process = _mission(coarse_office_file, tmp_path / "tty", child)
    os.close(child)
    try:
        terminal = _read_all(parent, process)
        stdout = process.stdout.read().decode()
        assert process.wait() == 0
    finally:
        if process.poll() is None:
            process.kill()
        os.close(parent)
    drawn = [d.decode() for d in terminal.split(b"\r\x1b[K") if d]
    for stage in ("verifying and grounding", "planning", "the executive model"):
        assert any(d.startswith(f"groundplan mission: {stage} (") for d in drawn), drawn
    assert terminal.endswith(b"\r\x1b[K")   # erased: the prompt comes back on a clean line
    assert "groundplan mission:" not in stdout and "plan: ok" in stdout

    piped = _mission(coarse_office_file, tmp_path / "pipe", subprocess.PIPE)
    quiet_out, errors = piped.communicate()
    assert piped.returncode == 0 and errors == b""
    assert quiet_out.decode().replace(str(tmp_path / "pipe"), "DIR") == \
        stdout.replace(str(tmp_path / "tty"), "DIR")
