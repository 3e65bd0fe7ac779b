"""The command layer: every command returns an Outcome, its text and value say what the engine did.

Runs on the coarse office (tests/conftest.py) so that missions take a second; answers are checked
against the scene index directly, exported files against the run folder's bytes.
"""

from __future__ import annotations

import filecmp
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.commands import (COMMANDS, Console, OutcomeKind, open_parentheses,
                              split_commands)
from engine.session import Session
from grammar.symbols import MISSION_EXAMPLE as MISSION


@pytest.fixture()
def console(coarse_office_file, coarse_office_index, tmp_path) -> Console:
    session = Session(str(coarse_office_file))
    session.scenes[str(coarse_office_file)] = coarse_office_index
    return Console(session, runs=tmp_path / "runs", base=tmp_path)


@pytest.fixture(scope="module")
def planned(coarse_office_file, coarse_office_index, tmp_path_factory) -> Console:
    """A console that has run the thesis' mission once (shared by read-only tests)."""
    session = Session(str(coarse_office_file))
    session.scenes[str(coarse_office_file)] = coarse_office_index
    folder = tmp_path_factory.mktemp("planned")
    console = Console(session, runs=folder / "runs", base=folder)
    assert console.run(MISSION).kind is OutcomeKind.OK
    return console


def test_a_question_lists_exactly_the_objects_the_index_holds(console, coarse_office_index):
    outcome = console.run("plants in hallway?")
    index = coarse_office_index
    hallways = set(index.rooms_by_type["hallway"])
    expected = {o for o in index.by_class["plant"] if index.room_of[o] in hallways}
    assert outcome.kind is OutcomeKind.OK
    assert {f.id for f in outcome.value.objects} == expected
    for found in outcome.value.objects:
        assert found.symbol in outcome.text and found.name in outcome.text


def test_show_followed_by_words_is_still_a_question(console):
    assert console.run("show plants in hallway").kind is OutcomeKind.OK


@pytest.mark.parametrize("text", ["frobnicate the thing", "plnts in hallway?", "step two",
                                  "load", "load vehicles", "export", "source", "verify",
                                  "(defclass", "[1, 2", "map", "explain", "show regions",
                                  "show rmpl", "help nothing", ")", "mission robot"])
def test_bad_input_is_an_error_outcome_with_a_message(console, text):
    outcome = console.run(text)
    assert outcome.kind is OutcomeKind.ERROR
    assert outcome.text.startswith(("error", "<console>:")) and outcome.text.endswith("\n")


@settings(max_examples=150, deadline=None)
@given(st.text(alphabet='abcdefghijklmnopqrstuvwxyz-_0123456789 ()[]",.?;:\'\n\\', max_size=40))
def test_no_input_escapes_as_an_exception(coarse_office_file, coarse_office_index, text):
    session = Session(str(coarse_office_file))
    session.scenes[str(coarse_office_file)] = coarse_office_index
    outcome = Console(session).run(text)
    assert outcome.kind is not OutcomeKind.INTERNAL, outcome.text


def test_a_mission_plans_and_writes_into_the_runs_folder(planned):
    run = planned.session.last_run
    assert run.feasible and run.out.parent == planned.runs
    assert run.out.name == "1-move-and-water-plant"
    assert (run.out / "qsp.json").is_file()


def test_show_plan_gives_every_planned_event_its_window(planned):
    outcome = planned.run("show plan")
    qsp = planned.session.last_run.plan.qsp
    assert outcome.kind is OutcomeKind.OK
    for event in qsp.events:
        assert any(line.split()[:1] == [event.label] for line in outcome.text.splitlines())


def test_show_rmpl_is_the_generated_files_and_parses(planned):
    from grammar.parse import parse

    text = planned.run("show rmpl").text
    run = planned.session.last_run
    assert text == ((run.out / "initial-state.rmpl").read_text()
                    + (run.out / "main.rmpl").read_text())
    names = {f.name for f in parse(text).forms if hasattr(f, "name")}
    assert "main" in names


def test_show_tpn_has_one_row_per_episode(planned):
    outcome = planned.run("show tpn")
    episodes = outcome.value.episodes
    assert len([line for line in outcome.text.splitlines() if line.strip().startswith("(")]) \
        == len(episodes)


def test_export_copies_every_file_of_the_run_byte_for_byte(planned, tmp_path):
    outcome = planned.run(f"export {tmp_path / 'copy'}")
    run = planned.session.last_run
    assert outcome.kind is OutcomeKind.OK
    for path in run.files.values():
        assert filecmp.cmp(path, tmp_path / "copy" / Path(path).name, shallow=False)


def test_export_refuses_to_overwrite_the_run_itself(planned):
    outcome = planned.run(f"export {planned.session.last_run.out}")
    assert outcome.kind is OutcomeKind.ERROR and "overwrite" in outcome.text


def test_the_map_marks_the_vehicle_at_the_model_start_and_every_target(planned):
    outcome = planned.run("map")
    model = planned.session.last_run.model
    picture = "".join(outcome.value.rows)
    assert picture.count("●") == 1
    assert 1 <= picture.count("◆") <= len(model.interest_regions)
    assert outcome.text.endswith("m wide\n")


def test_an_infeasible_deadline_is_explained_with_its_relaxation(console):
    outcome = console.run('["robot", "move-and-water", "plant", "hallway", (0,10)]')
    assert outcome.kind is OutcomeKind.INFEASIBLE
    explained = console.run("explain")
    conflict = console.session.last_run.plan.conflict
    assert explained.value is conflict
    assert conflict.explanation in explained.text
    assert conflict.relaxation.text in explained.text


def test_typed_rmpl_joins_the_domain_and_a_mission_uses_it(console):
    program = ("(define-control-program move-and-water-twice (robot plant)\n"
               "  (sequence (:slack t) (move robot (location plant))\n"
               "    (water robot plant) (water robot plant)))")
    defined = console.run(program)
    assert defined.kind is OutcomeKind.OK and "move-and-water-twice" in defined.text
    assert "move-and-water-twice" in console.vocabulary().actions
    run = console.run("mission robot move-and-water-twice plant hallway within 0..3600")
    assert run.kind is OutcomeKind.OK
    episodes = run.value.plan.qsp.episodes
    assert [e.activity for e in episodes].count("water") == 2 * len(run.value.problem.targets)


def test_a_parse_error_in_typed_rmpl_leaves_the_domain_as_it_was(console):
    before = console.session.domain()
    outcome = console.run("(define-control-program broken (robot)\n  (sequence (move robot)")
    assert outcome.kind is OutcomeKind.ERROR and "<console>:" in outcome.text
    assert set(console.session.domain().programs) == set(before.programs)


def test_verify_stops_before_grounding(console):
    outcome = console.run("verify " + MISSION)
    assert outcome.kind is OutcomeKind.OK and outcome.value.target_class == "plant"
    assert console.session.last_run is None


def test_plan_of_a_mission_stops_at_the_plan(console):
    outcome = console.run("plan " + MISSION)
    assert outcome.kind is OutcomeKind.OK and outcome.value.model is None
    assert console.run("plan").value is outcome.value.plan


def test_plan_of_rmpl_files(console, office_domain_file, tmp_path):
    (tmp_path / "two.rmpl").write_text(
        "(define-initial-state s () (:objects (plant-1 (make-instance 'plant :location 4))\n"
        "  (robot-1 (make-instance 'robot :id 1 :location 1))))\n"
        "(define-control-program main () (sequence (move-and-water robot-1 plant-1)))\n")
    outcome = console.run(f"plan {office_domain_file} two.rmpl")
    assert outcome.kind is OutcomeKind.OK, outcome.text
    assert [e.activity for e in outcome.value.qsp.episodes] == ["move", "water"]
    assert console.run("plan").value is outcome.value


def test_load_vehicles_and_domain(console, office_domain_file, tmp_path):
    from engine.scene.worlds import vehicles_path

    assert console.run(f"load vehicles {vehicles_path()}").kind is OutcomeKind.OK
    assert console.state.vehicles == vehicles_path()
    loaded = console.run(f"load domain {office_domain_file}")
    assert loaded.kind is OutcomeKind.OK and "move-and-water" in loaded.text


def test_load_world_changes_where_questions_go(console, coarse_office_file):
    outcome = console.run(f"load dsg {coarse_office_file}")
    assert outcome.kind is OutcomeKind.OK
    assert console.session.world == str(coarse_office_file)


def test_reset_forgets_the_mission_and_the_typed_rmpl(console):
    console.run("(define-control-program noop (robot) (sequence))")
    console.run("verify " + MISSION)
    assert console.run("reset").kind is OutcomeKind.OK
    assert "noop" not in console.session.domain().programs
    assert console.run("plan").kind is OutcomeKind.ERROR


def test_source_runs_each_command_of_a_file(console, tmp_path):
    script = tmp_path / "script.txt"
    script.write_text("# a comment\nhelp quit\n(defclass gadget ()\n  ())\nplnts?\n")
    outcome = console.run("source script.txt")
    assert "> help quit\n" in outcome.text and "... " in outcome.text
    assert "gadget" in console.session.domain().classes
    assert outcome.kind is OutcomeKind.ERROR   # the bad question is reported, the rest ran


def test_help_lists_every_command_with_one_line(console):
    text = console.run("help").text
    for info in COMMANDS:
        assert info.usage in text and info.summary in text


def test_quit_is_its_own_kind(console):
    assert console.run("quit").kind is OutcomeKind.QUIT
    assert console.run("exit").kind is OutcomeKind.QUIT


def test_show_state_names_the_world_and_the_plan(planned):
    text = planned.run("show state").text
    assert "plan        ok" in text and "office.sparkdsg" in text


def test_vocabulary_holds_the_scene_and_the_domain(console):
    console.run("plants?")
    words = console.vocabulary()
    assert "plant" in words.classes and "move-and-water" in words.actions
    assert "hallway" in words.room_types and "plant-1" in words.objects
    assert "O(70)" in words.ids and "map" in words.commands


def test_to_json_carries_the_value(planned):
    document = planned.run("plants in hallway?").to_json()
    assert document["kind"] == "ok" and document["value"]["objects"]


@given(st.lists(st.sampled_from(["(", ")", "a", " ", '"', ";", "\n", "\\"]), max_size=30))
def test_open_parentheses_counts_outside_strings_and_comments(chars):
    text = "".join(chars)
    depth, in_string, in_comment, escaped = 0, False, False, False
    for char in text:   # the oracle: a second, character-class scanner written independently
        if in_comment:
            if char == "\n":
                in_comment = False
            continue
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
            continue
        if char == '"':
            in_string = True
        elif char == ";":
            in_comment = True
        else:
            depth += (char == "(") - (char == ")")
    assert open_parentheses(text) == depth


def test_split_commands_joins_rmpl_until_it_balances():
    lines = ["(define-control-program p (r)", "  (sequence", "    (q r)))", "map", "", "# x",
             "plants?"]
    assert list(split_commands(lines)) == [
        "(define-control-program p (r)\n  (sequence\n    (q r)))", "map", "plants?"]


def test_loading_a_file_keeps_spark_dsg_notes_and_leaves_descriptor_1_alone(corpus,
                                                                             monkeypatch):
    """A face draws on descriptor 1 from its own thread: loading a file must not move it."""
    import os

    moved = []
    real_dup2 = os.dup2
    monkeypatch.setattr(os, "dup2", lambda a, b, *rest: (moved.append(b), real_dup2(a, b, *rest)))
    before = os.fstat(1)
    outcome = Console().run(f"load dsg {corpus / 'dsg' / 'spark_dsg_apartment_dsg.json'}")
    assert outcome.kind is OutcomeKind.OK
    assert "note: Loading file with outdated encoding" in outcome.text
    assert 1 not in moved
    assert os.fstat(1).st_ino == before.st_ino


_CORPUS_GRAPHS = ("spark_dsg_apartment_dsg.json", "hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_600.json",
                  "hydra_gnn_x8F5xyUWy9e_0_gt_partial_dsg_1447.json",
                  "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json")


@pytest.mark.parametrize("name", _CORPUS_GRAPHS)
def test_every_object_and_room_of_a_corpus_graph_can_be_named(corpus, name):
    """Names from real graphs (R1, trash-3, seating-12, ...) are never taken for keywords."""
    console = Console(world=str(corpus / "dsg" / name))
    index = console.session.scene()
    for object_name, node in index.by_name.items():
        outcome = console.run(f"where is {object_name}")
        assert outcome.kind is OutcomeKind.OK, outcome.text
        assert outcome.value.objects[0].id == node
    for room in index.room_by_name.values():
        outcome = console.run(f"what is in {index.scene.nodes[room].name}")
        assert outcome.kind is OutcomeKind.OK, outcome.text
        assert {f.id for f in outcome.value.objects} <= set(index.scene.contents(room))


def test_names_that_are_keywords_elsewhere_name_objects(coarse_office, tmp_path):
    """An object named 's' and one named 'room-3': words the grammar reserves elsewhere."""
    import dataclasses

    from engine.scene.dsg import save_scene_graph

    scene = coarse_office
    objects = [n for n in scene.nodes.values() if n.name.startswith("plant-")][:3]
    renamed = {objects[0].id: "s", objects[1].id: "room-3", objects[2].id: "seconds"}
    nodes = {i: (dataclasses.replace(n, name=renamed[i]) if i in renamed else n)
             for i, n in scene.nodes.items()}
    path = tmp_path / "renamed.sparkdsg"
    save_scene_graph(dataclasses.replace(scene, nodes=nodes), path)
    console = Console(world=str(path))
    for node, name in renamed.items():
        outcome = console.run(f"where is {name}?")
        assert outcome.kind is OutcomeKind.OK, outcome.text
        assert outcome.value.objects[0].id == node


def _windows(console: Console) -> dict:
    return {e.label: (e.earliest, e.latest) for e in console.session.last_run.plan.qsp.events}


def test_steps_dispatch_events_inside_their_planned_windows(console):
    assert console.run(MISSION).kind is OutcomeKind.OK
    first = console.run("step")
    assert first.kind is OutcomeKind.OK and first.value.events
    windows = _windows(console)
    assert console.run("step 2").kind is OutcomeKind.OK
    dispatched = console.state.dispatched
    assert len(dispatched) >= 3
    for event_id, time in dispatched.items():
        earliest, latest = windows[event_id]
        assert earliest - 1e-6 <= time <= latest + 1e-6, (event_id, time)
    assert "events to go" in first.text


def test_run_finishes_the_mission_and_writes_the_execution_files(console):
    console.run(MISSION)
    console.run("step")
    outcome = console.run("run")
    assert outcome.kind is OutcomeKind.OK and outcome.value.succeeded
    assert set(console.state.dispatched) == set(_windows(console))
    run = console.session.last_run
    assert {"execution.json", "executed.csv"} <= set(run.files)
    assert f"wrote {run.out}: execution.json, executed.csv" in outcome.text
    picture = console.run("map").value
    assert (picture.layers == 5).any()   # the executed path is drawn


def test_pause_stops_a_run_before_it_starts_and_resume_goes_on(console):
    console.run(MISSION)
    console.run("step")
    assert console.run("pause").kind is OutcomeKind.OK
    paused = console.run("run")
    assert "paused" in paused.text and paused.value.status.value == "running"
    resumed = console.run("resume")
    assert resumed.value.succeeded


def test_a_disturbance_is_replanned(console):
    console.run(MISSION)
    ready = console.run("execute seed 3 push")
    assert ready.kind is OutcomeKind.OK and "push" in ready.text
    outcome = console.run("run")
    assert outcome.value.replans and "replan" in outcome.text


def test_abort_ends_the_execution_as_failed(console):
    console.run(MISSION)
    console.run("step")
    outcome = console.run("abort")
    assert outcome.kind is OutcomeKind.INFEASIBLE and "failed" in outcome.text


def test_execute_rejects_an_unknown_disturbance(console):
    console.run(MISSION)
    outcome = console.run("execute bogus")
    assert outcome.kind is OutcomeKind.ERROR and "unknown disturbance" in outcome.text
