"""The benchmark harness: register cases, time them against their baselines, report medians.

A case is built once (its setup is not timed), then its run and its baseline are each timed
``repeat`` times; the median is reported with the ratio to the baseline's median. Timing lives
here and only here: tests never time anything.
"""

from __future__ import annotations

import importlib
import pkgutil
import statistics
import time
from dataclasses import asdict, dataclass
from typing import Callable

__all__ = ["Case", "Result", "register", "registered", "run", "discover"]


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
    """

    size: str
    run: Callable[[], object]
    baseline_name: str | None = None
    baseline: Callable[[], object] | None = None


@dataclass(frozen=True, slots=True)
class Result:
    name: str
    size: str
    median_s: float
    baseline: str | None
    baseline_median_s: float | None
    ratio: float | None

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class _Registered:
    name: str
    build: Callable[[], Case]
    repeat: int


_REGISTRY: dict[str, _Registered] = {}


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
        if module.name != "harness":
            importlib.import_module(f"bench.{module.name}")


def registered() -> list[str]:
    discover()
    return sorted(_REGISTRY)


def _median_time(work: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def run(names: list[str] | None = None, *, repeat: int | None = None) -> list[Result]:
    """Run the named benchmarks (all when ``names`` is empty), in name order.

    Raises
    ------
    KeyError
        When a name is not registered; the message lists the known names.
    """
    known = registered()
    chosen = names or known
    unknown = [n for n in chosen if n not in _REGISTRY]
    if unknown:
        raise KeyError(f"unknown benchmark {', '.join(unknown)}; known: {', '.join(known)}")
    results = []
    for name in chosen:
        entry = _REGISTRY[name]
        case = entry.build()
        times = repeat or entry.repeat
        median = _median_time(case.run, times)
        base = _median_time(case.baseline, times) if case.baseline is not None else None
        results.append(Result(
            name=name,
            size=case.size,
            median_s=median,
            baseline=case.baseline_name,
            baseline_median_s=base,
            ratio=(median / base) if base else None,
        ))
    return results
