"""Whole-process benchmarks: how long a new `groundplan` process takes for the everyday commands.

Each case runs the installed command line in a fresh Python process (imports included, as an
operator feels it), with the world already in the user's cache. The baseline is a bare
``python -c pass``: the floor any command starts from.
"""

from __future__ import annotations

import atexit
import shutil
import subprocess
import sys
import tempfile

from bench.harness import Case, register
from engine.scene import worlds
from grammar.symbols import MISSION_EXAMPLE



def _process(*argv: str):
    command = [sys.executable, "-m", "console.cli", *argv]
    return lambda: subprocess.run(command, check=False, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)


def _case(size: str, *argv: str) -> Case:
    return Case(size=size, run=_process(*argv), baseline_name="python -c pass",
                baseline=lambda: subprocess.run([sys.executable, "-c", "pass"], check=False))


@register("process-parse", repeat=7)
def parse_process() -> Case:
    return _case("groundplan parse domain.rmpl", "parse", str(worlds.domain_path()))


@register("process-query", repeat=7)
def query_process() -> Case:
    worlds.load_world("office")   # into the cache, as after the first use
    return _case('groundplan query "plants in hallways?"', "query", "plants in hallways?")


@register("process-mission-plan", repeat=5)
def mission_plan_process() -> Case:
    worlds.load_world("office")
    out = tempfile.mkdtemp(prefix="groundplan-bench-")
    atexit.register(shutil.rmtree, out, ignore_errors=True)
    return _case("groundplan mission ... --until plan", "mission", MISSION_EXAMPLE,
                 "--until", "plan", "--out", out)


@register("process-mission-model", repeat=5)
def mission_model_process() -> Case:
    out = tempfile.mkdtemp(prefix="groundplan-bench-")
    atexit.register(shutil.rmtree, out, ignore_errors=True)
    case = _case("groundplan mission ... --until model", "mission", MISSION_EXAMPLE,
                 "--until", "model", "--out", out)
    case.run()   # the world and its configuration space into the cache, as after the first use
    return case
