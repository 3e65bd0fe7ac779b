"""Benchmarks of the planner: STN consistency at scale and the office mission at 6 to 600 plants.

Builds its inputs in code (nothing read from the corpus); timing lives in bench.harness only.
"""

from __future__ import annotations

import random
from pathlib import Path

import networkx as nx

from bench.harness import Case, register
from engine.planning.domain import build_domain
from engine.planning.planner import plan
from engine.planning.kinds import PlanStatus
from engine.planning.stn import STN
from engine.planning.tpn import expand
from grammar.parse import parse, parse_file

__all__ = ["tpn_shaped_stn", "office_mission"]

_DOMAIN = Path(__file__).resolve().parent.parent / "engine" / "scene" / "worlds" / "office" / "domain.rmpl"


def tpn_shaped_stn(events: int, seed: int = 0) -> STN:
    """A random consistent network shaped like a TPN: a sequence of blocks, each a fork, a few
    parallel episodes with [lb, ub] and a join, plus a mission deadline."""
    rng = random.Random(seed)
    stn = STN(events)
    node = 0
    previous_join = None
    total_lb = 0.0
    while node + 4 <= events:
        width = min(rng.randint(1, 4), (events - node - 2) // 2)
        fork, join = node, node + 1
        node += 2
        longest = 0.0
        for _ in range(width):
            start, end = node, node + 1
            node += 2
            lb = rng.randint(0, 10)
            stn.add_interval(start, end, lb, lb + rng.randint(0, 20))
            stn.add_interval(fork, start, 0, None)
            stn.add_interval(end, join, 0, None)
            longest = max(longest, lb)
        total_lb += longest
        if previous_join is not None:
            stn.add_interval(previous_join, fork, 0, rng.choice([None, 5.0]))
        previous_join = join
    stn.add_interval(0, previous_join, 0, total_lb * 3 + 100)
    return stn


def _networkx_graph(stn: STN) -> nx.DiGraph:
    graph = nx.DiGraph()
    graph.add_nodes_from(range(stn.size))
    for edge in stn.edges:
        if graph.has_edge(edge.y, edge.x):
            graph[edge.y][edge.x]["weight"] = min(graph[edge.y][edge.x]["weight"], edge.weight)
        else:
            graph.add_edge(edge.y, edge.x, weight=edge.weight)
    return graph


def office_mission(plants: int, shape: str = "sequence", deadline: float | None = None) -> str:
    """The initial state and ``main`` of an office mission watering ``plants`` plants."""
    objects = [f"    (plant-{i} (make-instance 'plant :location {8070450532247000000 + i}))"
               for i in range(1, plants + 1)]
    objects.append("    (robot-1 (make-instance 'robot :id 1 :location 5774839202384754346))")
    names = " ".join(f"plant-{i}" for i in range(1, plants + 1))
    calls = "\n".join(f"      (move-and-water robot-1 plant-{i})" for i in range(1, plants + 1))
    upper = "" if deadline is None else f" :upper-bound {deadline:g}"
    return ("(define-initial-state start-state ()\n  (:objects\n" + "\n".join(objects) + "))\n"
            f"(define-control-program main (robot-1 {names})\n"
            f"  (with-temporal-constraint (simple-temporal :lower-bound 0{upper})\n"
            f"    ({shape} (:slack t)\n{calls})))\n")


def _stn_case(events: int) -> Case:
    stn = tpn_shaped_stn(events)
    graph = _networkx_graph(stn)

    def ours() -> bool:
        return stn.negative_cycle(recheck=True) is None

    return Case(size=f"{events:,} events, {len(stn.edges):,} edges", run=ours,
                baseline_name="networkx negative_edge_cycle",
                baseline=lambda: nx.negative_edge_cycle(graph))


def _cycle_case(events: int) -> Case:
    """The same network with a deadline 1 s shorter than its longest chain of lower bounds."""
    stn = tpn_shaped_stn(events)
    need = -stn.distances_from(stn.size - 1)[0]
    stn.add(stn.size - 1, 0, need - 1, label="too short")
    graph = _networkx_graph(stn)
    # networkx searches from one source: a virtual one reaches every event, as ours does.
    graph.add_weighted_edges_from((-1, node, 0.0) for node in range(stn.size))

    def ours() -> list:
        cycle = stn.negative_cycle(recheck=True)
        if cycle is None or "too short" not in cycle:
            raise RuntimeError("the negative cycle was not found")
        return cycle

    return Case(size=f"{events:,} events, {len(stn.edges):,} edges, inconsistent", run=ours,
                baseline_name="networkx find_negative_cycle",
                baseline=lambda: nx.find_negative_cycle(graph, -1))


@register("stn-cycle-1k", repeat=3)
def _() -> Case:
    return _cycle_case(1_000)


@register("stn-cycle-10k", repeat=1)
def _() -> Case:
    return _cycle_case(10_000)


@register("stn-consistency-1k", repeat=3)
def _() -> Case:
    return _stn_case(1_000)


@register("stn-consistency-10k", repeat=1)
def _() -> Case:
    return _stn_case(10_000)


def _mission_run(plants: int, shape: str):
    """Planning the office mission of ``plants`` plants (parsed now, not timed)."""
    domain_ast = parse_file(_DOMAIN)
    mission = parse(office_mission(plants, shape), f"{shape}-{plants}.rmpl")

    def run():
        result = plan(expand(build_domain([domain_ast, mission])))
        if result.qsp is None:
            raise RuntimeError(f"the {plants}-plant {shape} did not plan")
        return result

    return run


def _mission_case(plants: int, shape: str, growth: tuple[int, ...] = ()) -> Case:
    return Case(size=f"{plants} plants, {4 * plants} events", run=_mission_run(plants, shape),
                scale=plants, growth=tuple((n, _mission_run(n, shape)) for n in growth))


def _short_deadline_case(plants: int) -> Case:
    """The parallel sketch with a deadline 1 s shorter than its waterings alone: proved
    infeasible, explained and relaxed (the unary-resource bound, no ordering search)."""
    domain_ast = parse_file(_DOMAIN)
    mission = parse(office_mission(plants, "parallel", deadline=2 * plants - 1),
                    f"short-{plants}.rmpl")

    def run():
        result = plan(expand(build_domain([domain_ast, mission])))
        if result.status is not PlanStatus.INFEASIBLE or result.conflict.relaxation is None:
            raise RuntimeError(f"the {plants}-plant short parallel was not proved infeasible")
        return result

    return Case(size=f"{plants} plants, {4 * plants} events, deadline {2 * plants - 1} s",
                run=run)


for _plants in (8, 20, 100):
    register(f"plan-office-parallel-{_plants}-short", repeat=3)(
        lambda plants=_plants: _short_deadline_case(plants))


def _independent_choices_case(count: int) -> Case:
    """``count`` binary choices whose rewarding branch breaks its own check (a write at the
    instant of the check): only the all-zero combination plans; conflicts name one choice each."""
    things = "".join(
        f"(defclass thing-{i} () ((x :initarg :x :accessor x-{i} :type integer)))\n"
        f"(define-control-program need-{i} (o) (declare (primitive) (requires (at :start "
        f"(= (x-{i} o) 1))) (duration (simple :lower-bound 1 :upper-bound 1))))\n"
        f"(define-control-program set-{i} (o) (declare (primitive) (effect (at :start "
        f"(= (x-{i} o) 2))) (duration (simple :lower-bound 1 :upper-bound 1))))\n"
        for i in range(count))
    objects = "(define-initial-state s () (:objects " + " ".join(
        f"(a-{i} (make-instance 'thing-{i} :x 1))" for i in range(count)) + "))\n"
    branches = " ".join(
        f"(choose (with-choice :reward 10 (parallel (:slack nil) (need-{i} a-{i}) "
        f"(set-{i} a-{i}))) (with-choice :reward 0 (need-{i} a-{i})))" for i in range(count))
    params = " ".join(f"a-{i}" for i in range(count))
    program = parse(things + objects + f"(define-control-program main ({params}) "
                    f"(parallel {branches}))", f"choices-{count}.rmpl")

    def run():
        result = plan(expand(build_domain([program])))
        if result.status is not PlanStatus.OK or result.candidates > count + 1:
            raise RuntimeError(f"{count} independent choices took {result.candidates} candidates")
        return result

    return Case(size=f"{count} binary choices, {2 ** count} assignments", run=run)


register("plan-independent-choices-10", repeat=3)(lambda: _independent_choices_case(10))


# 100 to 600 in steps of 100 as well; the 600 rows time 100 to 500 again and give the growth
# exponent over 100-600 (issue 18: at most 1.2, and 600 of either shape under 2 s on a quiet
# machine).
_GROWTH = (100, 200, 300, 400, 500)
for _plants in (6, 60, 100, 200, 300, 400, 500, 600):
    for _shape in ("sequence", "parallel"):
        register(f"plan-office-{_shape}-{_plants}", repeat=3 if _plants < 100 else 1)(
            lambda plants=_plants, shape=_shape: _mission_case(
                plants, shape, _GROWTH if plants == 600 else ()))
