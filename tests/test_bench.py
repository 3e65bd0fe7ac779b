"""The bench's command line (python -m bench): rows stream, a failing case costs only its own row.

The cases here are registered for the test alone and take no time worth measuring; nothing is
timed or compared with a clock.
"""

from __future__ import annotations

import io
import json

import pytest

import bench.__main__ as bench_main
from bench import harness
from bench.harness import Case, Failure, Result


class _Recorder(io.StringIO):
    """An output that notes each write in the shared event list, in order with the cases' work."""

    def __init__(self, events: list[str]) -> None:
        super().__init__()
        self.events = events

    def write(self, text: str) -> int:
        self.events.append(f"write {text.split()[0] if text.split() else ''}")
        return super().write(text)


@pytest.fixture
def events(monkeypatch) -> list[str]:
    """Three registered cases, the middle one failing; the list records builds, runs and writes."""
    happened: list[str] = []
    monkeypatch.setattr(harness, "_REGISTRY", {})
    monkeypatch.setattr(harness, "discover", lambda: None)

    def case(name: str, fails: bool = False):
        def build() -> Case:
            happened.append(f"build {name}")
            if fails:
                raise ValueError("no objective:\nthe solver stopped")
            return Case(size="1 thing", run=lambda: happened.append(f"run {name}"),
                        baseline_name="nothing", baseline=lambda: None)
        harness.register(name, repeat=1)(build)

    case("a-first")
    case("b-broken", fails=True)
    case("c-last")
    return happened


def test_a_failing_case_prints_its_error_and_the_next_row_still_prints(events):
    out = io.StringIO()
    assert bench_main.main([], out) == bench_main.EXIT_FAILED
    header, first, broken, last = out.getvalue().splitlines()
    assert header.split()[:2] == ["name", "size"]
    assert first.startswith("a-first") and last.startswith("c-last")
    assert broken.split() == ["b-broken", "failed:", "ValueError:", "no", "objective:", "the",
                              "solver", "stopped"]
    assert "run c-last" in events


def test_rows_are_written_as_each_case_finishes(events):
    out = _Recorder(events)
    bench_main.main(["a-first", "b-broken", "c-last", "--repeat", "1"], out)
    assert events == ["write name", "build a-first", "run a-first", "write a-first",
                      "build b-broken", "write b-broken", "build c-last", "run c-last",
                      "write c-last"]


def test_json_is_one_object_per_line(events):
    out = _Recorder(events)
    assert bench_main.main(["--json", "c-last", "b-broken"], out) == bench_main.EXIT_FAILED
    rows = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [r["name"] for r in rows] == ["c-last", "b-broken"]
    assert set(rows[0]) == {"name", "size", "median_s", "baseline", "baseline_median_s", "ratio",
                            "exponent", "exponent_over"}
    assert rows[1] == {"name": "b-broken", "error": "ValueError: no objective: the solver stopped"}
    assert events.index("write {\"name\":") < events.index("build b-broken")


def test_every_row_ran_is_exit_zero_and_list_json_is_a_json_list(events):
    out = io.StringIO()
    assert bench_main.main(["a-first", "c-last"], out) == bench_main.EXIT_OK
    out = io.StringIO()
    assert bench_main.main(["--list", "--json"], out) == bench_main.EXIT_OK
    assert json.loads(out.getvalue()) == ["a-first", "b-broken", "c-last"]
    out = io.StringIO()
    assert bench_main.main(["--list"], out) == bench_main.EXIT_OK
    assert out.getvalue().split() == ["a-first", "b-broken", "c-last"]


def test_an_unknown_name_is_a_usage_error_before_anything_runs(events, capsys):
    out = io.StringIO()
    assert bench_main.main(["a-first", "no-such", "--json"], out) == bench_main.EXIT_BAD_INPUT
    assert json.loads(out.getvalue())["error"]["message"].startswith(
        "groundplan bench: unknown benchmark no-such")
    assert "unknown benchmark no-such" in capsys.readouterr().err
    assert events == []


def test_the_harness_yields_a_failure_row_for_a_broken_case(events):
    rows = list(harness.run(harness.select(["b-broken", "a-first"])))
    assert isinstance(rows[0], Failure) and isinstance(rows[1], Result)
    assert rows[0].name == "b-broken" and rows[1].baseline == "nothing"


def test_growth_exponent_is_the_log_log_slope():
    # Hand-derived: t = 3 n^1.5 at n = 1, 4, 9 (times 3, 24, 81), and a line through two points.
    assert harness.growth_exponent([(1, 3.0), (4, 24.0), (9, 81.0)]) == pytest.approx(1.5)
    assert harness.growth_exponent([(100, 0.2), (600, 1.2)]) == pytest.approx(1.0)


def test_a_case_with_a_growth_series_reports_its_exponent_and_span(monkeypatch):
    monkeypatch.setattr(harness, "_REGISTRY", {})
    monkeypatch.setattr(harness, "discover", lambda: None)
    ran: list[int] = []
    harness.register("grows", repeat=1)(lambda: Case(
        size="3 things", run=lambda: ran.append(3), scale=3,
        growth=((1, lambda: ran.append(1)), (2, lambda: ran.append(2)))))
    harness.register("flat", repeat=1)(lambda: Case(size="1 thing", run=lambda: None))
    grows, flat = harness.run(["grows", "flat"])
    assert sorted(ran) == [1, 2, 3]
    assert grows.exponent is not None and grows.exponent_over == (1, 3)
    assert flat.exponent is None and flat.exponent_over is None
    out = io.StringIO()
    assert bench_main.main(["grows", "flat"], out) == bench_main.EXIT_OK
    header, grows_line, flat_line = out.getvalue().splitlines()
    assert header.split()[-1] == "growth"
    assert grows_line.split()[-2].startswith("n^") and grows_line.split()[-1] == "(1-3)"
    assert flat_line.split()[-1] == "-"
