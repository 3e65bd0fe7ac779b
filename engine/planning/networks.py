"""Temporal-network files of other tools: MERS TPN XML, CCTP XML, HEATlab STNU and dollabs JSON.

Owns reading those files into one typed TemporalNetwork and judging it (consistency, strong and
dynamic controllability) through engine.planning.stn. It does not plan and it writes nothing.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from grammar.errors import GroundplanError

from engine.planning import stn as stnlib
from engine.planning import stnu
from engine.planning.values import bound_text

__all__ = ["NetworkFormatError", "Link", "TemporalNetwork", "NetworkReport", "read_network",
           "analyse"]

_MERS = "{http://mers.csail.mit.edu/tpn}"


class NetworkFormatError(GroundplanError, ValueError):
    """A temporal-network file that cannot be read: names the file and what is wrong."""


@dataclass(frozen=True, slots=True)
class Link:
    """A temporal link ``lb <= t_end - t_start <= ub`` (``ub`` may be infinite).

    ``contingent`` links are set by nature within the bounds; ``guarded`` links hold only under
    some assignment of the file's decision variables. A finite bound is the exact number the file
    writes (a Fraction of its text); an open one is a float infinity.
    """

    start: int
    end: int
    lb: Fraction | float
    ub: Fraction | float
    contingent: bool
    name: str
    guarded: bool = False


@dataclass(frozen=True, slots=True)
class TemporalNetwork:
    """Events (names in the file) and links; ``format``: tpn, cctp, stnu-json or tpn-json."""

    file: str
    format: str
    events: tuple[str, ...]
    links: tuple[Link, ...]

    @property
    def contingent_links(self) -> tuple[Link, ...]:
        return tuple(link for link in self.links if link.contingent)

    @property
    def guarded(self) -> bool:
        return any(link.guarded for link in self.links)


@dataclass(frozen=True, slots=True)
class NetworkReport:
    """The verdicts on a network and the figures behind them.

    Without a contingent link a network is strongly and dynamically controllable exactly when it
    is consistent. ``reasons`` explains each negative verdict.
    """

    network: TemporalNetwork
    consistent: bool
    strongly_controllable: bool
    dynamically_controllable: bool
    reasons: tuple[str, ...]
    conflict: tuple[str, ...]

    def to_json(self) -> dict:
        """The ``network --json`` document (docs/formats.md)."""
        network = self.network
        return {"file": network.file, "format": network.format,
                "events": len(network.events), "links": len(network.links),
                "contingent_links": len(network.contingent_links),
                "guarded": network.guarded, "consistent": self.consistent,
                "strongly_controllable": self.strongly_controllable,
                "dynamically_controllable": self.dynamically_controllable,
                "conflict": list(self.conflict), "reasons": list(self.reasons)}


def _number(text: str | None, file: str, what: str) -> Fraction | float:
    """The number a file writes, exactly as written: ``0.29999999999999999`` is not 0.3."""
    if text is None:
        raise NetworkFormatError(f"{file}: {what} has no value")
    cleaned = text.strip()
    if cleaned.lower() in ("infinity", "inf", "+infinity"):
        return math.inf
    if cleaned.lower() in ("-infinity", "-inf"):
        return -math.inf
    try:
        return Fraction(cleaned)
    except ValueError:
        raise NetworkFormatError(f"{file}: {what} is {cleaned!r}, not a number") from None


class _Events:
    def __init__(self) -> None:
        self.names: list[str] = []
        self.index: dict[str, int] = {}

    def __call__(self, name: str) -> int:
        if name not in self.index:
            self.index[name] = len(self.names)
            self.names.append(name)
        return self.index[name]


def _read_mers(root: ET.Element, file: str) -> TemporalNetwork:
    events = _Events()
    links: list[Link] = []
    for tpn in root.iter(f"{_MERS}tpn"):
        for event in tpn.iter(f"{_MERS}event"):
            events(event.findtext(f"{_MERS}id", "").strip())
        for kind in ("temporal-constraint", "episode"):
            for element in tpn.iter(f"{_MERS}{kind}"):
                ident = element.findtext(f"{_MERS}id", "?").strip()
                start = element.findtext(f"{_MERS}from-event")
                end = element.findtext(f"{_MERS}to-event")
                if start is None or end is None:
                    raise NetworkFormatError(f"{file}: {kind} {ident} lacks from-event/to-event")
                duration = element.find(f"{_MERS}duration")
                bounds = None if duration is None else next(iter(duration), None)
                if bounds is None:
                    lb, ub, contingent = 0.0, math.inf, False
                else:
                    lb = _number(bounds.findtext(f"{_MERS}lower-bound", "0"), file,
                                 f"the lower bound of {ident}")
                    ub = _number(bounds.findtext(f"{_MERS}upper-bound", "Infinity"), file,
                                 f"the upper bound of {ident}")
                    contingent = bounds.tag == f"{_MERS}set-bounded-uncertain-duration"
                guard = element.find(f"{_MERS}guard")
                guarded = guard is not None and guard.findtext(
                    f"{_MERS}boolean-constant", "").strip() != "true"
                name = element.findtext(f"{_MERS}name", ident).strip()
                links.append(Link(events(start.strip()), events(end.strip()), lb, ub, contingent,
                                  f"{ident} ({name})", guarded))
    return TemporalNetwork(file, "tpn", tuple(events.names), tuple(links))


def _read_cctp(root: ET.Element, file: str) -> TemporalNetwork:
    events = _Events()
    links: list[Link] = []
    for constraint in root.iter("CONSTRAINT"):
        ident = constraint.findtext("ID", "?").strip()
        start, end = constraint.findtext("START"), constraint.findtext("END")
        if start is None or end is None:
            raise NetworkFormatError(f"{file}: constraint {ident} lacks START/END")
        kind = constraint.findtext("TYPE", "Controllable").strip().lower()
        links.append(Link(
            events(start.strip()), events(end.strip()),
            _number(constraint.findtext("LOWERBOUND", "0"), file, f"LOWERBOUND of {ident}"),
            _number(constraint.findtext("UPPERBOUND", "Infinity"), file, f"UPPERBOUND of {ident}"),
            kind.startswith("uncontrollable"),
            constraint.findtext("NAME", ident).strip(),
            constraint.find("GUARD") is not None))
    return TemporalNetwork(file, "cctp", tuple(events.names), tuple(links))


def _read_stnu_json(document: object, file: str) -> TemporalNetwork:
    if not isinstance(document, dict) or "constraints" not in document:
        raise NetworkFormatError(f"{file}: expected a JSON object with 'nodes' and 'constraints' "
                                 "(HEATlab STNU)")
    events = _Events()
    for node in document.get("nodes", []):
        events(str(node["node_id"]))
    links = []
    for number, item in enumerate(document["constraints"]):
        try:
            start, end = events(str(item["first_node"])), events(str(item["second_node"]))
            kind = item.get("type", "stc")
            lb = _json_number(item.get("min_duration", 0))
            ub = item.get("max_duration")
            ub = math.inf if ub is None else _json_number(ub)
        except (KeyError, TypeError, ValueError) as error:
            raise NetworkFormatError(
                f"{file}: constraint {number} is malformed ({error})") from None
        links.append(Link(start, end, lb, ub, kind == "stcu", f"{kind} {item['first_node']}->"
                          f"{item['second_node']} [{bound_text(lb)}, {bound_text(ub)}]"))
    return TemporalNetwork(file, "stnu-json", tuple(events.names), tuple(links))


def _json_number(value: object) -> Fraction | float:
    """A JSON number (read as a Fraction of its text, ``_read_json``) or a numeric string."""
    if isinstance(value, bool) or not isinstance(value, (int, float, Fraction, str)):
        raise TypeError(f"{value!r} is not a number")
    if isinstance(value, str):
        return _number(value, "", "")
    return math.inf if value == math.inf else Fraction(value)


def _dollabs_bound(value: object, file: str, what: str) -> Fraction | float:
    if value is None:
        return math.inf
    if isinstance(value, (int, Fraction)) and not isinstance(value, bool):
        return Fraction(value)
    return _number(str(value), file, what)


def _read_dollabs(document: dict, file: str) -> TemporalNetwork:
    """The dollabs plan-schema TPN: nodes list their outgoing arcs (activities, delays) and
    temporal constraints; an arc or constraint names its end node, its start is the lister."""
    events = _Events()
    links: list[Link] = []
    starts: dict[str, str] = {}
    for uid, item in document.items():
        if isinstance(item, dict) and "activities" in item:
            events(uid)
            for arc in item.get("activities", ()):
                starts[arc] = uid
            for constraint in item.get("constraints", ()):
                starts[constraint] = uid
    arcs = {uid: item for uid, item in document.items() if isinstance(item, dict)
            and "end-node" in item and "activities" not in item
            and item.get("tpn-type") not in ("network", "temporal-constraint")}
    for uid, item in arcs.items():
        # A constraint attached to an arc starts where the arc starts.
        for constraint in item.get("constraints", ()):
            if uid in starts:
                starts.setdefault(constraint, starts[uid])
    for uid, item in document.items():
        if not isinstance(item, dict) or (uid not in arcs
                                          and item.get("tpn-type") != "temporal-constraint"):
            continue
        if uid not in starts or "end-node" not in item:
            raise NetworkFormatError(f"{file}: {item.get('tpn-type')} {uid} is listed by no node "
                                     "or has no end-node")
        start, end = events(starts[uid]), events(str(item["end-node"]))
        if uid in arcs:
            # An arc orders its end after its start; its bounds come from its constraints.
            links.append(Link(start, end, 0.0, math.inf, False,
                              f"{uid} ({item.get('name', item.get('tpn-type'))})"))
            continue
        bounds = item.get("value", [0, None])
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise NetworkFormatError(f"{file}: temporal constraint {uid} has no [lb, ub]")
        links.append(Link(start, end, _dollabs_bound(bounds[0], file, f"{uid} lb"),
                          _dollabs_bound(bounds[1], file, f"{uid} ub"), False, uid))
    return TemporalNetwork(file, "tpn-json", tuple(events.names), tuple(links))


def read_network(path: str | Path) -> TemporalNetwork:
    """Read a ``.tpn`` (MERS XML), ``.cctp`` (CCTP XML), HEATlab STNU or dollabs TPN ``.json``.

    Raises
    ------
    NetworkFormatError
        When the file is not one of these formats or is malformed.
    OSError
        When the file cannot be read.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8", errors="replace")
    file = str(path)
    if text.lstrip().startswith(("{", "[")):
        try:
            # Numbers exactly as written, not rounded to a float.
            document = json.loads(text, parse_float=Fraction)
        except json.JSONDecodeError as error:
            raise NetworkFormatError(
                f"{file}:{error.lineno}: not valid JSON: {error.msg}") from None
        if isinstance(document, dict) and any(isinstance(v, dict) and "tpn-type" in v
                                              for v in document.values()):
            return _read_dollabs(document, file)
        return _read_stnu_json(document, file)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        line = error.position[0] if error.position else 0
        raise NetworkFormatError(f"{file}:{line}: not valid XML ({error})") from None
    if root.tag.startswith(_MERS):
        return _read_mers(root, file)
    if root.tag == "CCTP":
        return _read_cctp(root, file)
    raise NetworkFormatError(f"{file}: root element <{root.tag}> is neither a MERS <tpns> nor a "
                             "<CCTP>", )


def analyse(network: TemporalNetwork) -> NetworkReport:
    """Consistency (all durations free), then strong and dynamic controllability.

    Guarded links are all taken as active: the verdict is the one for every decision made at once.

    Examples
    --------
    >>> net = TemporalNetwork("x", "stnu-json", ("a", "b", "c"),
    ...     (Link(0, 1, 20, 40, True, "c1"), Link(1, 2, 0, 10, False, "r")))
    >>> report = analyse(net)
    >>> report.consistent, report.strongly_controllable, report.dynamically_controllable
    (True, False, True)
    """
    n = len(network.events)
    plain = stnlib.STN(n)
    # Exact integers (one scale for all): a float would merge 2**53 and 2**53 + 1.
    for link, (lb, ub) in zip(network.links, stnu.exact_bounds(network.links)):
        plain.add_interval(link.start, link.end, lb, ub, link.name)
    cycle = plain.negative_cycle()
    reasons: list[str] = []
    conflict: tuple[str, ...] = ()
    if cycle is not None:
        conflict = tuple(dict.fromkeys(str(label) for label in cycle))
        reasons.append("inconsistent: the bounds on this cycle cannot hold together: "
                       + ", ".join(conflict))
    contingents = [stnu.ContingentLink(link.start, link.end, link.lb, link.ub, link.name)
                   for link in network.links if link.contingent]
    if not contingents:
        # Without contingent links every schedule is the agent's: strongly and dynamically
        # controllable exactly when consistent.
        return NetworkReport(network, cycle is None, cycle is None, cycle is None,
                             tuple(reasons), conflict)
    requirements = [stnu.RequirementLink(link.start, link.end, link.lb, link.ub, link.name)
                    for link in network.links if not link.contingent]
    if cycle is not None:
        return NetworkReport(network, False, False, False, tuple(reasons), conflict)
    strong = stnu.strongly_controllable(n, requirements, contingents)
    dynamic = stnu.dynamically_controllable(n, requirements, contingents)
    if not strong.controllable:
        reasons.append("not strongly controllable: " + (strong.reason or ""))
    if not dynamic.controllable:
        reasons.append("not dynamically controllable: " + (dynamic.reason or ""))
    return NetworkReport(network, True, strong.controllable, dynamic.controllable,
                         tuple(reasons), conflict)
