"""The benchmark harness: register cases, time them against their baselines, yield one row each.

A case is built once (its setup is not timed), then its run and its baseline are each timed
``repeat`` times; the median is reported with the ratio to the baseline's median, and for a case
with a growth series the fitted exponent of its time over its sizes. A case that
raises becomes a Failure row and the next case still runs. Timing lives here and only here: tests
never time anything. Printing the rows is bench/report.py's work, the command line bench/__main__.py's.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass

__all__ = ["Case", "Result", "Failure", "Row", "register", "registered", "select", "run",
           "discover", "growth_exponent"]


@dataclass(frozen=True, slots=True)
class Case:
    """What one benchmark times.

    Parameters
    ----------
    size
        The input's size in words, e.g. ``"0.70 MB, 10,000 objects"``.
    run
        The work measured.
    baseline_name, baseline
        What the work is compared with (a physical floor or a naive version), or None.
    scale, growth
        The input's size as a number and the same work at other sizes, ``(size, run)`` each:
        the harness times those too and fits how the time grows (``Result.exponent``).
    prepare
        What each run of ``run`` needs first and is not part of what it times (a process
        started and ready, for the time it takes to quit), or None.
    """

    size: str
    run: Callable[[], object]
    baseline_name: str | None = None
    baseline: Callable[[], object] | None = None
    scale: float | None = None
    growth: tuple[tuple[float, Callable[[], object]], ...] = ()
    prepare: Callable[[], object] | None = None   # before each timed run of ``run``, untimed


@dataclass(frozen=True, slots=True)
class Result:
    """A case that ran: its median time beside its baseline's; for a case with a ``growth``,
    the exponent ``k`` of the least-squares fit ``time ~ size ** k`` over its sizes and its own
    (1 is linear), and the sizes it spans."""

    name: str
    size: str
    median_s: float
    baseline: str | None
    baseline_median_s: float | None
    ratio: float | None
    exponent: float | None = None
    exponent_over: tuple[float, float] | None = None

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class Failure:
    """A case that raised while it was built or timed: the exception's type and message."""

    name: str
    error: str

    def to_json(self) -> dict:
        return asdict(self)


Row = Result | Failure


@dataclass(frozen=True, slots=True)
class _Registered:
    name: str
    build: Callable[[], Case]
    repeat: int


_REGISTRY: dict[str, _Registered] = {}
# The modules of this package that hold no cases (importing __main__ would run the program).
_NOT_CASES = frozenset({"__main__", "harness", "report"})


def register(name: str, *, repeat: int = 5) -> Callable[[Callable[[], Case]], Callable[[], Case]]:
    """Decorate a function that builds a Case; the name is what `groundplan bench NAME` selects."""

    def decorate(build: Callable[[], Case]) -> Callable[[], Case]:
        if name in _REGISTRY:
            raise ValueError(f"benchmark {name!r} is registered twice")
        _REGISTRY[name] = _Registered(name, build, repeat)
        return build

    return decorate


def discover() -> None:
    """Import every benchmark module of this package, so that their cases register."""
    import bench

    for module in pkgutil.iter_modules(bench.__path__):
        if module.name not in _NOT_CASES:
            importlib.import_module(f"bench.{module.name}")


def registered() -> list[str]:
    discover()
    return sorted(_REGISTRY)


def select(names: list[str] | None = None) -> list[str]:
    """The benchmarks to run: the named ones in the order given, or all of them in name order.

    Raises
    ------
    KeyError
        When a name is not registered; the message lists the known names.
    """
    known = registered()
    chosen = list(names or known)
    unknown = [n for n in chosen if n not in _REGISTRY]
    if unknown:
        raise KeyError(f"unknown benchmark {', '.join(unknown)}; known: {', '.join(known)}")
    return chosen


def _median_time(work: Callable[[], object], repeat: int,
                 prepare: Callable[[], object] | None = None) -> float:
    times = []
    for _ in range(repeat):
        if prepare is not None:
            prepare()
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def growth_exponent(points: list[tuple[float, float]]) -> float:
    """The slope of log time on log size (least squares) over ``(size, seconds)`` points.

    >>> round(growth_exponent([(100, 1.0), (200, 4.0), (400, 16.0)]), 6)
    2.0
    """
    xs = [math.log(size) for size, _ in points]
    # A run too short for the clock to see counts as one nanosecond, not as a log of zero.
    ys = [math.log(max(seconds, 1e-9)) for _, seconds in points]
    mean_x, mean_y = statistics.fmean(xs), statistics.fmean(ys)
    return (sum((x - mean_x) * (y - mean_y) for x, y in zip(xs, ys)) /
            sum((x - mean_x) ** 2 for x in xs))


def _one_line(error: Exception) -> str:
    message = " ".join(str(error).split())
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def _measure(entry: _Registered, repeat: int | None) -> Row:
    try:
        case = entry.build()
        times = repeat or entry.repeat
        median = _median_time(case.run, times, case.prepare)
        base = _median_time(case.baseline, times) if case.baseline is not None else None
        points = [(size, _median_time(work, times)) for size, work in case.growth]
    except Exception as error:   # one broken case must not cost the rows after it
        return Failure(entry.name, _one_line(error))
    if points and case.scale is not None:
        points.append((case.scale, median))
    sizes = [size for size, _ in points]
    return Result(
        name=entry.name,
        size=case.size,
        median_s=median,
        baseline=case.baseline_name,
        baseline_median_s=base,
        ratio=(median / base) if base else None,
        exponent=growth_exponent(points) if len(points) > 1 else None,
        exponent_over=(min(sizes), max(sizes)) if len(points) > 1 else None,
    )


def run(names: list[str], *, repeat: int | None = None) -> Iterator[Row]:
    """Measure each of ``names`` (from select) in turn, yielding its row as soon as it is done."""
    for name in names:
        yield _measure(_REGISTRY[name], repeat)
