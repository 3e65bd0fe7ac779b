"""Simple temporal networks: the maths of time, nothing else.

Owns consistency (sparse, incremental, negative-cycle extraction), all-pairs bounds, windows and
the minimal dispatchable network; controllability of contingent links is engine.planning.stnu's. Knows no
RMPL, no TPN, no files.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Hashable, Iterable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "INF",
    "STN",
    "Edge",
    "DispatchableNetwork",
    "floyd_warshall",
    "minimal_dispatchable",
]

INF = math.inf


@dataclass(frozen=True, slots=True)
class Edge:
    """One distance-graph edge: ``x - y <= weight``, with the caller's label for explanations."""

    x: int
    y: int
    weight: int | float
    label: Hashable


@dataclass(frozen=True, slots=True)
class _Closing:
    """A negative admissible edge found inside a strongly connected component: it closes a
    negative cycle through the component's ``members``."""

    edge: int
    members: frozenset[int]


class STN:
    """A simple temporal network as a distance graph.

    ``add(x, y, b)`` states ``x - y <= b``: an edge from ``y`` to ``x`` of weight ``b``. The network
    is consistent when no cycle has negative total weight; a consistent network keeps a feasible
    potential (a schedule) that the incremental check repairs locally when one edge is added.
    Weights may be Python ints (exact at any size: engine.planning.planner works in integer ticks) or
    floats; the network keeps whatever arithmetic its weights use. A ``slack`` (say an instant)
    makes every full check keep a schedule with that much room on each ordering where the
    network allows, so that orderings added one by one later mostly hold already or move few
    events; it changes which schedule is kept, never which networks are consistent.

    Examples
    --------
    >>> stn = STN(3)
    >>> stn.add_interval(0, 1, 2, 5, label="a")      # 2 <= t1 - t0 <= 5
    >>> stn.add_interval(1, 2, 3, 4, label="b")
    >>> stn.is_consistent()
    True
    >>> stn.try_add(2, 0, 4, label="deadline")        # t2 - t0 <= 4: needs at least 5
    ['deadline', 'b', 'a']
    >>> stn.is_consistent(), len(stn.edges)
    (True, 4)
    """

    def __init__(self, events: int = 0, slack: int | float = 0) -> None:
        self.slack = slack
        self.edges: list[Edge] = []
        self._out: list[list[int]] = [[] for _ in range(events)]
        self._in: list[list[int]] = [[] for _ in range(events)]
        self._potential: list[int | float] = [0] * events
        self._potential_valid = True
        self._trail: list[tuple[int, float]] = []

    # ------------------------------------------------------------ building

    @property
    def size(self) -> int:
        """The number of events."""
        return len(self._out)

    def add(self, x: int, y: int, b: float, label: Hashable = None) -> None:
        """Add ``x - y <= b`` without checking; ``is_consistent`` checks the whole network later."""
        if b == INF:
            return
        self._out[y].append(len(self.edges))
        self._in[x].append(len(self.edges))
        self.edges.append(Edge(x, y, b, label))
        # With a slack, an ordering the schedule meets without room asks for a check too: the
        # check spreads the schedule (or finds it cannot).
        room = self.slack if b <= 0 else 0
        if self._potential_valid and self._potential[y] + b - room < self._potential[x]:
            self._potential_valid = False

    def add_interval(self, start: int, end: int, lb: float | None, ub: float | None,
                     label: Hashable = None) -> None:
        """Add ``lb <= end - start <= ub``; None or infinity leaves that side open."""
        if ub is not None and ub != INF:
            self.add(end, start, ub, label)
        if lb is not None and lb != -INF:
            self.add(start, end, -lb, label)

    def copy(self) -> STN:
        """An independent copy (edges are immutable and shared)."""
        other = STN(0, self.slack)
        other.edges = list(self.edges)
        other._out = [list(out) for out in self._out]
        other._in = [list(into) for into in self._in]
        other._potential = list(self._potential)
        other._potential_valid = self._potential_valid
        return other

    # ------------------------------------------------------------ consistency

    def is_consistent(self) -> bool:
        """Whether some schedule meets every constraint (no negative cycle)."""
        return self.negative_cycle() is None

    def negative_cycle(self, recheck: bool = False) -> list[Hashable] | None:
        """The labels of the edges on one negative cycle, or None when the network is consistent.

        Goldberg & Radzik's (1993) Bellman-Ford from a virtual source: each pass orders the
        events that can still improve topologically over the admissible edges (reduced cost
        <= 0) and scans them in that order, so a chain of any length settles in one pass; a
        strongly connected set of admissible edges with a negative one is the cycle. Rigid
        [0, 0] links make zero-cost components, scanned to a fixpoint as one unit. The labels
        come in the order of the walk (each edge ends where the next starts). The schedule kept
        from the last check answers at once unless ``recheck`` is set; with a ``slack``, the
        schedule kept is spread (``_spread``) where the network allows.
        """
        if self._potential_valid and not recheck:
            return None
        arcs = self._arcs(0)
        dist, parent, closing = self._settle(arcs)
        if closing is not None:
            return self._component_cycle(arcs, dist, closing)
        if parent is not None:
            return self._parent_cycle(parent)
        if self.slack:
            dist = self._spread(dist)
        self._adopt(dist)
        return None

    def _arcs(self, slack: int | float) -> list[list[tuple[int, int | float, int]]]:
        """The out-arcs (head, weight, edge index) of every event; with ``slack``, each
        ordering edge (``x - y <= w``, ``w <= 0``) that no direct opposite bound holds within
        ``slack`` of its own bound weighs ``slack`` less."""
        edges = self.edges
        if not slack:
            return [[(edges[i].x, edges[i].weight, i) for i in out] for out in self._out]
        opposite: dict[tuple[int, int], int | float] = {}
        for edge in edges:
            key = (edge.y, edge.x)
            if edge.weight < opposite.get(key, INF):
                opposite[key] = edge.weight
        arcs = []
        for out in self._out:
            row = []
            for i in out:
                edge = edges[i]
                w = edge.weight
                if w <= 0 and opposite.get((edge.x, edge.y), INF) >= slack - w:
                    w = w - slack
                row.append((edge.x, w, i))
            arcs.append(row)
        return arcs

    def _spread(self, tight: list[int | float]) -> list[int | float]:
        """A schedule that keeps every ordering ``slack`` longer than it must where the network
        allows, else ``tight``. A schedule whose orderings hold with room to spare absorbs the
        small shifts that later orderings ask for (an instant apart, say): a repair stops at the
        first event with room, where a tight schedule passes a shift down a whole chain."""
        dist, parent, closing = self._settle(self._arcs(self.slack))
        # Shorter orderings only: the spread schedule meets every edge as it stands. When the
        # extra room closes a negative cycle (a deadline with none to spare), none is taken.
        return dist if parent is None and closing is None else tight

    def _settle(self, arcs) -> tuple[list[int | float], list[int] | None, _Closing | None]:
        """Goldberg-Radzik over ``arcs`` from a virtual source: the distances, and on a negative
        cycle either the closing edge of one (found inside an admissible component) or the
        parent edges, which then hold one (n passes without settling)."""
        n = len(arcs)
        dist: list[int | float] = [0] * n
        parent = [-1] * n
        labelled: Iterable[int] = range(n)
        # Every pass does at least a Bellman-Ford round's work, so n passes without settling
        # prove a negative cycle; then the parent graph holds one.
        for _ in range(n + 1):
            roots = [u for u in labelled if any(dist[u] + w < dist[x] for x, w, _ in arcs[u])]
            if not roots:
                return dist, None, None
            components, closing = self._admissible_components(arcs, dist, roots)
            if closing is not None:
                return dist, None, closing
            labelled = self._scan(arcs, dist, parent, components)
        return dist, parent, None

    def _admissible_components(self, arcs, dist: list[float], roots: list[int]
                               ) -> tuple[list[list[int]], _Closing | None]:
        """Tarjan's strongly connected components of the admissible edges reachable from
        ``roots``, in reverse topological order; stops at a negative edge inside one."""
        n = len(arcs)
        index = [-1] * n
        low = [0] * n
        on_stack = bytearray(n)
        component_of = [-1] * n
        pending: list[int] = []
        components: list[list[int]] = []
        counter = 0
        for root in roots:
            if index[root] >= 0:
                continue
            index[root] = low[root] = counter
            counter += 1
            pending.append(root)
            on_stack[root] = 1
            stack, positions = [root], [0]
            while stack:
                u = stack[-1]
                out, position, du = arcs[u], positions[-1], dist[u]
                descended = False
                while position < len(out):
                    x, w, _ = out[position]
                    position += 1
                    if du + w - dist[x] > 0:
                        continue
                    if index[x] < 0:
                        index[x] = low[x] = counter
                        counter += 1
                        pending.append(x)
                        on_stack[x] = 1
                        positions[-1] = position
                        stack.append(x)
                        positions.append(0)
                        descended = True
                        break
                    if on_stack[x] and index[x] < low[u]:
                        low[u] = index[x]
                if descended:
                    continue
                stack.pop()
                positions.pop()
                if stack and low[u] < low[stack[-1]]:
                    low[stack[-1]] = low[u]
                if low[u] != index[u]:
                    continue
                number = len(components)
                members = []
                while True:
                    v = pending.pop()
                    on_stack[v] = 0
                    component_of[v] = number
                    members.append(v)
                    if v == u:
                        break
                for v in members:
                    dv = dist[v]
                    for x, w, i in arcs[v]:
                        if component_of[x] == number and dv + w < dist[x]:
                            return components, _Closing(i, frozenset(members))
                components.append(members)
        return components, None

    def _scan(self, arcs, dist: list[float], parent: list[int],
              components: list[list[int]]) -> list[int]:
        """Relax every edge out of the components in topological order; the events improved."""
        changed: set[int] = set()
        for members in reversed(components):
            queue = deque(members)
            queued = set(members)
            inside = set(members) if len(members) > 1 else ()
            while queue:
                u = queue.popleft()
                queued.discard(u)
                du = dist[u]
                for x, w, i in arcs[u]:
                    if du + w < dist[x]:
                        dist[x] = du + w
                        parent[x] = i
                        changed.add(x)
                        # Inside a zero-cost component an improvement spreads to every member.
                        if x in inside and x not in queued:
                            queued.add(x)
                            queue.append(x)
        return sorted(changed)

    def _component_cycle(self, arcs, dist: list[float], closing: _Closing) -> list[Hashable]:
        """The closing edge and an admissible path inside its component from its head back to
        its tail (breadth-first, so the path is short)."""
        edge = self.edges[closing.edge]
        start, goal = edge.x, edge.y
        via = {start: -1}
        queue = deque([start])
        while queue and goal not in via:
            u = queue.popleft()
            du = dist[u]
            for x, w, i in arcs[u]:
                if x in closing.members and x not in via and du + w - dist[x] <= 0:
                    via[x] = i
                    queue.append(x)
        path = []
        node = goal
        while node != start:
            path.append(via[node])
            node = self.edges[via[node]].y
        return [self.edges[i].label for i in reversed(path)] + [edge.label]

    def _adopt(self, potential: list[float]) -> None:
        # A fresh schedule meets every edge, and still does once later edges are undone, so the
        # repairs logged for undo no longer apply.
        self._potential = potential
        self._potential_valid = True
        self._trail.clear()

    def _parent_cycle(self, parent: list[int]) -> list[Hashable] | None:
        state = [0] * self.size  # 0 unseen, 1 on the current walk, 2 finished
        for start in range(self.size):
            walk = []
            node = start
            while node != -1 and state[node] == 0:
                state[node] = 1
                walk.append(node)
                edge = parent[node]
                node = -1 if edge < 0 else self.edges[edge].y
            if node != -1 and state[node] == 1:
                cycle = []
                current = node
                while True:
                    edge = self.edges[parent[current]]
                    cycle.append(parent[current])
                    current = edge.y
                    if current == node:
                        break
                for member in walk:
                    state[member] = 2
                return [self.edges[i].label for i in reversed(cycle)]
            for member in walk:
                state[member] = 2
        return None

    def try_add(self, x: int, y: int, b: float, label: Hashable = None) -> list[Hashable] | None:
        """Add ``x - y <= b`` and repair the schedule locally; on a negative cycle, undo the edge.

        Only events whose time must move are visited: either ``x`` and what must precede it move
        earlier, or ``y`` and what must follow it move later, whichever touches fewer edges (the
        two repairs are searched with growing budgets). Returns None when the network stays
        consistent, else the labels of the cycle that the new edge closes (the edge's label first).
        """
        if b == INF:
            return None
        if not self._potential_valid and self.negative_cycle() is not None:
            raise ValueError("try_add needs a consistent network; check it first")
        potential = self._potential
        new_index = len(self.edges)
        self.edges.append(Edge(x, y, b, label))
        self._out[y].append(new_index)
        self._in[x].append(new_index)
        if potential[y] + b >= potential[x]:
            return None
        budget = 64
        while True:
            repair = self._repair(x, y, b, True, budget) or self._repair(x, y, b, False, budget)
            if repair is not None:
                break
            budget *= 4
        later, shift, cycle = repair
        if cycle is not None:
            self.edges.pop()
            self._out[y].pop()
            self._in[x].pop()
            return [label] + [self.edges[i].label for i in cycle]
        sign = 1 if later else -1
        for event, amount in shift.items():
            self._trail.append((event, potential[event]))
            potential[event] += sign * amount
        return None

    def _repair(self, x: int, y: int, b: float, earlier: bool, budget: int
                ) -> tuple[bool, dict[int, float], list[int] | None] | None:
        """How far each event must move for the new edge ``x - y <= b`` (Ramalingam & Reps).

        Dijkstra from ``x`` over the out-edges (events moving earlier) or from ``y`` over the
        in-edges (events moving later): with the old schedule every reduced cost is >= 0, so each
        event settles once; reaching the other end closes a negative cycle, returned as the
        indices of its other edges in walk order after the new one. None when more than
        ``budget`` edges would be scanned.
        """
        potential, edges = self._potential, self.edges
        origin, goal = (x, y) if earlier else (y, x)
        adjacency = self._out if earlier else self._in
        excess = potential[x] - (potential[y] + b)
        shift = {origin: excess}
        parent: dict[int, int] = {}
        settled: set[int] = set()
        heap = [(-excess, origin)]
        scanned = 0
        while heap:
            negative, u = heapq.heappop(heap)
            if u in settled or -negative < shift[u]:
                continue
            settled.add(u)
            if u == goal:
                walk = []
                node = goal
                while node != origin:
                    walk.append(parent[node])
                    edge = edges[parent[node]]
                    node = edge.y if earlier else edge.x
                # Earlier: the walk runs x -> ... -> y backwards; later: y <- ... <- x forwards.
                return not earlier, shift, walk[::-1] if earlier else walk
            du = shift[u]
            out = adjacency[u]
            scanned += len(out)
            if scanned > budget:
                return None
            pu = potential[u]
            for index in out:
                edge = edges[index]
                v = edge.x if earlier else edge.y
                reduced = edge.weight + pu - potential[v] if earlier else \
                    edge.weight + potential[v] - pu
                moved = du - reduced
                if moved > shift.get(v, 0) and v not in settled:
                    shift[v] = moved
                    parent[v] = index
                    heapq.heappush(heap, (-moved, v))
        return not earlier, shift, None

    def schedule_meets(self, x: int, y: int, b: float) -> bool:
        """Whether the schedule kept from the last check already has ``x - y <= b``.

        True means ``try_add(x, y, b)`` will succeed at once; False says nothing.
        """
        return self._potential_valid and self._potential[x] - self._potential[y] <= b

    def mark(self) -> tuple[int, int]:
        """A point to come back to with ``undo`` (edges and schedule repairs since then)."""
        return len(self.edges), len(self._trail)

    def undo(self, mark: tuple[int, int]) -> None:
        """Remove every edge added since ``mark`` and restore the schedule of that time."""
        edges, trail = mark
        while len(self.edges) > edges:
            edge = self.edges.pop()
            self._out[edge.y].pop()
            self._in[edge.x].pop()
        while len(self._trail) > trail:
            event, old = self._trail.pop()
            self._potential[event] = old

    # ------------------------------------------------------------ bounds

    def schedule(self) -> list[float]:
        """One schedule meeting every constraint (times relative to an arbitrary origin).

        Raises
        ------
        ValueError
            When the network is inconsistent.
        """
        if self.negative_cycle() is not None:
            raise ValueError("the network is inconsistent")
        return list(self._potential)

    def distances_from(self, origin: int, reverse: bool = False) -> list[int | float]:
        """Shortest-path distances from ``origin`` (Dijkstra on costs reduced by the schedule).

        ``distances_from(o)[e]`` is the tightest implied bound on ``t_e - t_o``; with
        ``reverse=True`` it is the tightest bound on ``t_o - t_e``.
        """
        potential = self.schedule()
        reduced, _ = self._dijkstra(origin, reverse, potential)
        sign = -1 if reverse else 1
        return [r + sign * (potential[v] - potential[origin]) if r != INF else INF
                for v, r in enumerate(reduced)]

    def tightest_path(self, origin: int, target: int, reverse: bool = False) -> list[Hashable]:
        """The labels of the edges whose sum is ``distances_from(origin, reverse)[target]``
        (empty when ``target`` is ``origin`` or out of reach), from ``origin`` on."""
        reduced, parent = self._dijkstra(origin, reverse, self.schedule())
        labels = []
        node = target
        while node != origin and parent[node] >= 0:
            edge = self.edges[parent[node]]
            labels.append(edge.label)
            node = edge.y if not reverse else edge.x
        return labels[::-1]

    def _dijkstra(self, origin: int, reverse: bool, potential: list
                  ) -> tuple[list[int | float], list[int]]:
        n = self.size
        adjacency: list[list[tuple[int, int | float, int]]] = [[] for _ in range(n)]
        for index, edge in enumerate(self.edges):
            # The reduced cost of y -> x is w + p[y] - p[x] >= 0; reversed, x -> y.
            cost = edge.weight + potential[edge.y] - potential[edge.x]
            if reverse:
                adjacency[edge.x].append((edge.y, cost, index))
            else:
                adjacency[edge.y].append((edge.x, cost, index))
        reduced: list[int | float] = [INF] * n
        parent = [-1] * n
        reduced[origin] = 0
        heap = [(0, origin)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > reduced[u]:
                continue
            for v, w, index in adjacency[u]:
                if d + w < reduced[v]:
                    reduced[v] = d + w
                    parent[v] = index
                    heapq.heappush(heap, (d + w, v))
        return reduced, parent

    def windows(self, origin: int) -> tuple[np.ndarray, np.ndarray]:
        """Earliest and latest time of every event relative to ``origin`` (infinite when open)."""
        latest = np.array(self.distances_from(origin))
        earliest = -np.array(self.distances_from(origin, reverse=True))
        return earliest, latest

    def apsp(self) -> np.ndarray:
        """All-pairs tightest bounds: ``D[y, x]`` bounds ``t_x - t_y`` (Floyd-Warshall; small).

        Exact: integer weights beyond a float's 53 bits make it a matrix of Python ints.
        """
        exact = any(isinstance(e.weight, int) and abs(e.weight) > 2 ** 53 for e in self.edges)
        matrix = np.full((self.size, self.size), INF, dtype=object if exact else float)
        for i in range(self.size):
            matrix[i, i] = 0
        for edge in self.edges:
            if edge.weight < matrix[edge.y, edge.x]:
                matrix[edge.y, edge.x] = edge.weight
        return floyd_warshall(matrix)


def floyd_warshall(matrix: np.ndarray) -> np.ndarray:
    """All-pairs shortest paths of a weight matrix (``inf`` where no edge), vectorised per pivot.

    A negative diagonal entry in the result means a negative cycle.

    >>> floyd_warshall(np.array([[0.0, 5.0], [-2.0, 0.0]])).tolist()
    [[0.0, 5.0], [-2.0, 0.0]]
    """
    distances = np.array(matrix, dtype=object if matrix.dtype == object else float)
    for k in range(distances.shape[0]):
        np.minimum(distances, distances[:, k, None] + distances[None, k, :], out=distances)
    return distances


# ------------------------------------------------------------------ dispatchable form


@dataclass(frozen=True, slots=True)
class DispatchableNetwork:
    """The minimal dispatchable network (Muscettola et al. 1998).

    ``leader[e]`` is the event that represents ``e``'s rigid component, ``offset[e]`` is
    ``t_e - t_leader``; ``edges`` are the undominated distance-graph edges among leaders
    (``x - y <= weight``, labels are None).
    """

    leader: np.ndarray
    offset: np.ndarray
    edges: tuple[Edge, ...]


def minimal_dispatchable(stn: STN) -> DispatchableNetwork:
    """Collapse rigid components and drop dominated edges of a consistent STN.

    Parameters
    ----------
    stn
        A consistent network, small enough for all-pairs bounds.

    Raises
    ------
    ValueError
        When the network is inconsistent.

    Examples
    --------
    >>> s = STN(3)
    >>> s.add_interval(0, 1, 1, 2); s.add_interval(1, 2, 1, 2); s.add_interval(0, 2, 0, 10)
    >>> sorted((e.x, e.y, e.weight) for e in minimal_dispatchable(s).edges)
    [(0, 1, -1.0), (1, 0, 2.0), (1, 2, -1.0), (2, 1, 2.0)]
    """
    if not stn.is_consistent():
        raise ValueError("the network is inconsistent")
    d = stn.apsp()
    n = stn.size
    leader = np.arange(n)
    offset = np.zeros(n, dtype=d.dtype)
    for e in range(n):
        for f in range(e):
            if leader[f] == f and d[f, e] != INF and d[f, e] == -d[e, f]:
                leader[e], offset[e] = f, d[f, e]
                break
    leaders = [e for e in range(n) if leader[e] == e]
    kept = []
    for a in leaders:
        for b in leaders:
            if a == b or d[a, b] == INF:
                continue
            dominated = False
            for c in leaders:
                if c in (a, b) or d[a, c] == INF or d[c, b] == INF:
                    continue
                if d[a, c] + d[c, b] != d[a, b]:
                    continue
                # Upper-dominated: a non-negative edge implied through c by non-negative parts;
                # lower-dominated: a negative edge implied by negative parts (the 1998 rules).
                if (d[a, b] >= 0 and d[c, b] >= 0) or (d[a, b] < 0 and d[a, c] < 0):
                    dominated = True
                    break
            if not dominated:
                weight = d[a, b]
                kept.append(Edge(int(b), int(a), weight if d.dtype == object else float(weight),
                                 None))
    return DispatchableNetwork(leader, offset, tuple(kept))
