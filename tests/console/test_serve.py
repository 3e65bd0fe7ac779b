"""`groundplan serve`: its command line (exit codes, the loopback default), and the console in a
real browser: headless Chromium opens the page, a question is typed, the answer appears, and a
screenshot is kept (``GROUNDPLAN_SCREENSHOTS=DIR`` keeps it beyond the test's own folder).

The browser is driven over the DevTools protocol with aiohttp's websocket client (textual-serve's
own dependency); the terminal's text is read from the bytes the page's websocket receives. The
only waits are for readiness, generous, and each ends as soon as what it waits for is there.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from console import serve
from console.cli import _build_parser, main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
READY = 300.0   # seconds: a cold start on a loaded machine; every wait ends when it is met

# Before the page's own script: keep what the terminal's websocket receives, decoded as one
# stream, where the test can read it.
CAPTURE = """
window.__seen = "";
const Native = window.WebSocket;
const decoder = new TextDecoder();
window.WebSocket = function (url, protocols) {
  const socket = protocols === undefined ? new Native(url) : new Native(url, protocols);
  socket.addEventListener("message", (event) => {
    if (typeof event.data !== "string") {
      window.__seen += decoder.decode(new Uint8Array(event.data), {stream: true});
    }
  });
  return socket;
};
window.WebSocket.prototype = Native.prototype;
"""
_ESCAPES = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[()][0-9A-Za-z]|\x1b[=>78]")


def test_serve_listens_on_loopback_unless_told_otherwise():
    args = _build_parser().parse_args(["serve"])
    assert (args.host, args.port, args.world) == ("127.0.0.1", 8000, "office")
    args = _build_parser().parse_args(["serve", "--host", "0.0.0.0", "--port", "9001"])
    assert (args.host, args.port) == ("0.0.0.0", 9001)


def test_each_tab_runs_this_pythons_tui_on_the_world_quoted():
    name = "my world's $HOME; file.sparkdsg"
    # the shell textual-serve starts it with reads back exactly these words, nothing expanded
    assert shlex.split(serve.app_command(name)) == [sys.executable, "-m", "console.cli", "tui",
                                                    "--world", name]
    assert serve.public_url("::1", 8000) == "http://[::1]:8000"
    assert serve.public_url("127.0.0.1", 8000) == "http://127.0.0.1:8000"


@pytest.mark.parametrize("argv, says", [
    (["serve", "--port", "99999"], "is not a port number"),
    (["serve", "--port", "http"], "is not a port number"),
    (["serve", "--world", "nowhere"], "no built-in world or file named 'nowhere'"),
])
def test_bad_input_is_exit_2_before_anything_is_served(argv, says, capsys):
    assert main(argv) == 2
    assert says in capsys.readouterr().err


def test_a_port_in_use_is_exit_2_with_the_reason(capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", "--port", str(port)]) == 2
    assert "in use" in capsys.readouterr().err


# ---------------------------------------------------------------- in a real browser


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait(ready, what: str, timeout: float = READY):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = ready()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"not ready after {timeout:.0f} s: {what}")


def _answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=5) as response:
            return response.status == 200
    except OSError:
        return False


def _listening(port: int) -> set[str]:
    """The IPv4 addresses listening on ``port``, read from the kernel's own table."""
    found = set()
    for row in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = row.split()[1], row.split()[3]
        address, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:   # 0A: LISTEN
            found.add(socket.inet_ntoa(bytes.fromhex(address)[::-1]))
    return found


def _stop(process: subprocess.Popen | None) -> None:
    if process is not None and process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/net/tcp").is_file(), reason="no /proc/net/tcp to read")
def test_the_server_listens_on_loopback_only_and_ctrl_c_ends_it_with_0(tmp_path):
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "serve", "--port", str(port)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        cwd=tmp_path)
    try:
        _wait(lambda: _answers(f"http://127.0.0.1:{port}/") or server.poll() is not None,
              "the server's page")
        assert _listening(port) == {"127.0.0.1"}
        server.send_signal(signal.SIGINT)
        assert server.wait(timeout=READY) == 0
    finally:
        _stop(server)


class _DevTools:
    """Just enough of the DevTools protocol: numbered commands, their results, over a websocket."""

    def __init__(self, socket_) -> None:
        self.socket, self.ids = socket_, itertools.count(1)

    async def __call__(self, method: str, **params) -> dict:
        number = next(self.ids)
        await self.socket.send_json({"id": number, "method": method, "params": params})
        while True:
            message = await self.socket.receive_json()
            if message.get("id") == number:
                if "error" in message:
                    raise AssertionError(f"{method}: {message['error']}")
                return message.get("result", {})

    async def screen_text(self) -> str:
        found = await self("Runtime.evaluate", expression="window.__seen || ''")
        return _ESCAPES.sub("", found["result"].get("value", ""))

    async def until(self, text: str, timeout: float = READY) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            seen = await self.screen_text()
            if text in seen:
                return seen
            await asyncio.sleep(0.3)
        raise AssertionError(f"{text!r} never appeared; the screen's last text: {seen[-1500:]!r}")


async def _ask_in_the_browser(debugging: str, page: str, shot: Path) -> str:
    import aiohttp

    async with aiohttp.ClientSession() as client:
        async with client.get(f"{debugging}/json/list") as response:
            targets = await response.json()
        target = next(t for t in targets if t["type"] == "page")
        async with client.ws_connect(target["webSocketDebuggerUrl"], max_msg_size=0) as ws:
            cdp = _DevTools(ws)
            await cdp("Page.enable")
            await cdp("Page.addScriptToEvaluateOnNewDocument", source=CAPTURE)
            await cdp("Page.navigate", url=page)
            await cdp.until("a question, a mission or a command")   # the command line is drawn
            await cdp("Runtime.evaluate",
                      expression="document.querySelector('.xterm-helper-textarea').focus()")
            await cdp("Input.insertText", text="where is plant-3?")
            for kind in ("keyDown", "keyUp"):
                await cdp("Input.dispatchKeyEvent", type=kind, key="Enter", code="Enter",
                          windowsVirtualKeyCode=13, text="\r" if kind == "keyDown" else "")
            seen = await cdp.until("is in R(5) (hallway-south")
            await asyncio.sleep(1.0)   # the frame after the answer, for the picture only
            picture = await cdp("Page.captureScreenshot", format="png")
            shot.write_bytes(base64.b64decode(picture["data"]))
            return seen


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="no chromium on this machine (Debian package "
                    "'chromium'): the browser test needs a real browser")
def test_the_console_in_a_real_browser_answers_a_question(coarse_office_file, tmp_path):
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "console.cli", "serve", "--world", str(coarse_office_file),
         "--port", str(port)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, cwd=tmp_path)
    browser = None
    try:
        page = f"http://127.0.0.1:{port}/"
        _wait(lambda: _answers(page) or server.poll() is not None, "the server's page")
        assert server.poll() is None, "groundplan serve stopped"
        profile = tmp_path / "chromium"
        browser = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--window-size=1400,900", f"--user-data-dir={profile}",
             "--remote-debugging-port=0", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        active = profile / "DevToolsActivePort"
        _wait(lambda: active.is_file() and active.read_text().count("\n") >= 1,
              "chromium's debugging port")
        debugging = f"http://127.0.0.1:{active.read_text().split()[0]}"
        shot = tmp_path / "serve.png"
        seen = asyncio.run(_ask_in_the_browser(debugging, page, shot))
        keep = os.environ.get("GROUNDPLAN_SCREENSHOTS")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, Path(keep) / shot.name)
            (Path(keep) / "serve.txt").write_text(seen)
        assert "is in R(5) (hallway-south, a hallway)" in seen   # the answer, in the log
        assert shot.stat().st_size > 10_000   # a real picture; looked at by the one who ran it
    finally:
        _stop(browser)
        _stop(server)
