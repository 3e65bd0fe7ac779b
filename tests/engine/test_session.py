"""The Session as the faces use it: one operator's domain, scenes and missions, typed results."""

from __future__ import annotations

import json

import pytest

from console.render import ProgramSummary, answer_sentence
from grammar.command import parse_mission, parse_query
from grammar.emit import emit
from grammar.errors import RMPLSyntaxError
from grammar.symbols import MISSION_EXAMPLE as THESIS
from engine import session as engine
from engine.files import FolderError, TargetError
from engine.grounding.verify import UnknownActionError
from engine.planning.domain import DomainError
from engine.session import Session

VISIT = """
(define-control-program move-and-look (robot plant)
  (sequence (:slack t)
    (move robot (location plant))
    (look robot plant)))

(define-control-program look (robot plant)
  (declare (primitive)
    (requires (over :all (= (location robot) (location plant))))
    (duration (simple :lower-bound 1 :upper-bound 2))))
"""


@pytest.fixture
def session(coarse_office_file) -> Session:
    return Session(world=coarse_office_file)


def test_parse_and_summarise_a_file(office_domain_file):
    session = Session()
    (program,) = session.parse_rmpl([office_domain_file])
    summary = ProgramSummary.of("domain.rmpl", program)
    assert summary == ProgramSummary("domain.rmpl", 5, 9, 5, 0, False)
    assert summary.to_json()["control_programs"] == 9
    assert emit(program).startswith("(defpackage #:office)")


def test_the_faces_names_are_named_by_the_session():
    assert engine.PlanStatus.OK.value == "ok"
    assert engine.Stage("plan") is engine.Stage.PLAN
    assert engine.TourOrder("as-found") is engine.TourOrder.AS_FOUND
    assert engine.symbol(8070450532247991688) == "p(62856)"
    with pytest.raises(AttributeError):
        engine.no_such_name


def test_a_scene_is_opened_once_and_asked(session):
    assert session.scene() is session.scene()
    answer = session.ask(parse_query("plants in hallways?"))
    sentence = answer_sentence(answer)
    assert len(answer.objects) == 6 and sentence.startswith("6 plants")
    assert json.loads(json.dumps(answer.to_json())) == answer.to_json()
    described = session.describe_world()
    assert described.layers["rooms"] == len(described.rooms) > 0
    assert set(described.to_json()) >= {"mesh_faces", "layers", "rooms", "objects_by_class"}


def test_a_mission_is_kept_as_the_last_run(session, tmp_path):
    run = session.mission(parse_mission(THESIS), out=tmp_path, until=engine.Stage.PLAN)
    assert session.last_run is run and run.feasible
    assert set(run.files) == {"initial-state.rmpl", "main.rmpl", "qsp.json"}
    assert run.to_json()["status"] == "ok" and len(run.to_json()["targets"]) == 6


def test_rmpl_typed_in_joins_the_domain_and_a_mission_uses_it(session, tmp_path):
    domain = session.define(VISIT)
    assert {"move-and-look", "look", "move-and-water"} <= set(domain.programs)
    run = session.mission(parse_mission(THESIS.replace("move-and-water", "move-and-look")),
                          out=tmp_path, until=engine.Stage.PLAN)
    assert run.feasible and run.verified.program.name == "move-and-look"
    again = session.define(VISIT.replace(":upper-bound 2", ":upper-bound 3"))
    assert len([p for p in session.domain_programs for f in p.forms
                if getattr(f, "name", None) == "look"]) == 1
    assert again.programs["look"].body.duration.upper == 3


def test_bad_rmpl_typed_in_leaves_the_domain_as_it_was(session):
    session.define(VISIT)
    before = session.domain_programs
    with pytest.raises(RMPLSyntaxError):
        session.define("(define-control-program broken (robot)")
    with pytest.raises(DomainError):
        session.define("(define-control-program main () (no-such-program))")
    assert session.domain_programs is before


def test_load_domain_replaces_the_domain(session, office_domain_file, tmp_path):
    session.define(VISIT)
    session.load_domain([office_domain_file])
    assert len(session.domain_programs) == 1
    with pytest.raises(UnknownActionError, match="move-and-look"):
        session.mission(parse_mission(THESIS.replace("move-and-water", "move-and-look")),
                        out=tmp_path)


def test_plan_and_networks_are_results_not_exceptions(fixtures, office_domain_file, tmp_path):
    corrected = fixtures / "thesis" / "corrected"
    result = Session().plan([office_domain_file, corrected / "listing-3.4.rmpl",
                             corrected / "listing-3.5.rmpl"])
    assert result.status is engine.PlanStatus.OK and result.qsp is not None
    network = tmp_path / "n.json"
    network.write_text(json.dumps({"nodes": [{"node_id": "a"}, {"node_id": "b"}], "constraints": [
        {"first_node": "a", "second_node": "b", "min_duration": 5, "max_duration": 3}]}))
    report = Session().check_network(network)
    assert report.consistent is False and report.to_json()["events"] == 2


# ------------------------------------------------------------ export: only into its own folders

TIGHT = THESIS.replace("(0,3600)", "(0,30)")   # infeasible: plans, writes three files, fast


def _contents(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_export_refuses_a_folder_of_the_users_and_leaves_it_as_it_was(session, tmp_path):
    session.mission(parse_mission(TIGHT), out=tmp_path / "run", until=engine.Stage.PLAN)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "main.rmpl").write_text("(define-control-program main () (sequence))\n")
    (mine / "qsp.json").write_text('{"hand": "written"}\n')
    before = _contents(mine)
    with pytest.raises(FolderError, match="not written by groundplan"):
        session.export(mine)
    assert _contents(mine) == before


def test_export_replaces_an_earlier_export_whole_and_says_so(session, tmp_path):
    first = session.mission(parse_mission(THESIS), out=tmp_path / "one", until=engine.Stage.MODEL)
    copy = tmp_path / "copy"
    exported = session.export(copy)
    assert exported.folder == copy.resolve() and not exported.replaced
    assert {p.name for p in exported.files} == set(first.files)
    second = session.mission(parse_mission(TIGHT), out=tmp_path / "two", until=engine.Stage.PLAN)
    again = session.export(copy)
    assert again.replaced and again.folder.is_absolute()
    assert set(_contents(copy)) == {*second.files, ".groundplan-run.json"}   # no model, no map
    for name, path in second.files.items():
        assert (copy / name).read_bytes() == path.read_bytes()


def test_export_outside_the_working_folder_says_so_and_is_refused_where_confined(
        session, tmp_path, monkeypatch):
    session.mission(parse_mission(TIGHT), out=tmp_path / "run", until=engine.Stage.PLAN)
    working = tmp_path / "work" / "here"
    working.mkdir(parents=True)
    monkeypatch.chdir(working)
    inside = session.export("copy")
    assert inside.folder == working / "copy" and not inside.outside
    with pytest.raises(TargetError, match="refusing to reach outside"):
        session.export("../../etc", within=(working,))
    assert not (tmp_path / "etc").exists()
    outside = session.export("../../etc")
    assert outside.outside and outside.folder == (tmp_path / "etc").resolve()
    assert (tmp_path / "etc" / "main.rmpl").read_bytes() == \
        session.last_run.files["main.rmpl"].read_bytes()
