"""Readers of the corpus' temporal-network files and their expected verdicts (SOURCES.tsv)."""

from __future__ import annotations

import csv

import pytest

from engine.planning.networks import Link, NetworkFormatError, TemporalNetwork, analyse, read_network


def _rows(corpus):
    folder = corpus / "tpn-bench"
    with open(folder / "SOURCES.tsv", newline="") as handle:
        for row in csv.DictReader(handle, delimiter="\t"):
            if row["expected_consistent"] == "-":
                continue
            sub = "heatlab" if row["repo"].startswith("HEATlab") else "cdru"
            yield folder / sub / row["path"].rsplit("/", 1)[-1], row


def _expected(text: str) -> bool | None:
    return None if text == "-" else text == "True"


def test_every_expected_answer_of_tpn_bench(corpus):
    checked = 0
    for path, row in _rows(corpus):
        report = analyse(read_network(path))
        assert report.consistent == _expected(row["expected_consistent"]), path.name
        for field, got in (("expected_SC", report.strongly_controllable),
                           ("expected_DC", report.dynamically_controllable)):
            want = _expected(row[field])
            if want is not None:
                assert got == want, (path.name, field)
        checked += 1
    assert checked == 17


def test_the_other_corpus_files_read_and_judge(corpus):
    for path in sorted((corpus / "tpn-bench" / "cdru").glob("*")) + \
            sorted((corpus / "tpn").glob("*.cctp")) + sorted((corpus / "tpn").glob("*.tpn")):
        network = read_network(path)
        report = analyse(network)
        assert network.events and network.links
        assert report.consistent in (True, False)


def test_inconsistent_files_name_the_cycle(corpus):
    report = analyse(read_network(corpus / "tpn-bench" / "cdru" / "Route1_2_1.cctp"))
    assert not report.consistent and report.conflict
    assert "inconsistent" in report.reasons[0]


def test_contingent_durations_are_read(corpus):
    network = read_network(corpus / "tpn-bench" / "cdru" / "test2.tpn")
    assert network.format == "tpn" and len(network.contingent_links) == 3
    heat = read_network(corpus / "tpn-bench" / "heatlab" / "dynamic1.json")
    assert heat.format == "stnu-json" and len(heat.contingent_links) == 2


def test_bad_files_are_reported(tmp_path):
    cases = {
        "broken.tpn": ("<tpns xmlns='http://mers.csail.mit.edu/tpn'><tpn>", "not valid XML"),
        "other.xml": ("<svg/>", "neither a MERS"),
        "bad.json": ("{\"nodes\": [", "not valid JSON"),
        "shape.json": ("[1, 2]", "expected a JSON object"),
        "nan.cctp": ("<CCTP><CONSTRAINT><START>a</START><END>b</END><LOWERBOUND>x</LOWERBOUND>"
                     "</CONSTRAINT></CCTP>", "not a number"),
        "ends.cctp": ("<CCTP><CONSTRAINT><START>a</START></CONSTRAINT></CCTP>", "lacks START/END"),
    }
    for name, (text, message) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(NetworkFormatError, match=message):
            read_network(path)


def test_network_without_contingent_links_is_controllable_exactly_when_consistent():
    net = TemporalNetwork("x", "stnu-json", ("a", "b"), (Link(0, 1, 1, 2, False, "r"),))
    report = analyse(net)
    assert (report.consistent, report.strongly_controllable,
            report.dynamically_controllable) == (True, True, True)
    bad = TemporalNetwork("x", "stnu-json", ("a", "b"),
                          (Link(0, 1, 1, 2, False, "r"), Link(1, 0, 0, 0, False, "back")))
    report = analyse(bad)
    assert (report.consistent, report.strongly_controllable,
            report.dynamically_controllable) == (False, False, False)


def test_dollabs_tpn_json(corpus):
    network = read_network(corpus / "tpn" / "dollabs__plan-schema__main.tpn.json")
    assert network.format == "tpn-json" and len(network.events) == 13
    delays = [link for link in network.links if link.name.startswith("tc-")]
    assert len(delays) == 6 and all((d.lb, d.ub) == (10, 10) for d in delays)
    assert analyse(network).consistent


def test_dollabs_reader_rejects_orphans(tmp_path):
    path = tmp_path / "orphan.tpn.json"
    path.write_text('{"tc-1": {"tpn-type": "temporal-constraint", "end-node": "n", '
                    '"value": [1, 2]}, "n": {"tpn-type": "state", "activities": []}}')
    with pytest.raises(NetworkFormatError, match="listed by no node"):
        read_network(path)
