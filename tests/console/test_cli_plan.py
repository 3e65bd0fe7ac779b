"""`groundplan plan` and `groundplan network`: tables, JSON, exit codes."""

from __future__ import annotations

import io
import json
from pathlib import Path

from console.cli import EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, main

REPOSITORY = Path(__file__).resolve().parents[2]
OFFICE = str(REPOSITORY / "engine" / "scene" / "worlds" / "office" / "domain.rmpl")
THESIS = REPOSITORY / "tests" / "fixtures" / "thesis" / "corrected"
STATE = str(THESIS / "listing-3.4.rmpl")
MAIN = str(THESIS / "listing-3.5.rmpl")


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def test_plan_prints_a_table_of_events_windows_and_activities():
    code, text = run("plan", OFFICE, STATE, MAIN)
    assert code == EXIT_OK
    # A move takes the robot off its place at its start and puts it down at its end, two writes
    # a strict instant (1 ms) apart; each move starts strictly after the watering before it.
    assert text.splitlines()[0] == "main: planned, 6 activities, 6 causal links, 7 threat orderings"
    assert "e11    6.005     100     ends (water robot-1 plant-3)" in text


def test_plan_json_is_the_qsp(tmp_path):
    code, text = run("plan", OFFICE, STATE, MAIN, "--json")
    assert code == EXIT_OK
    data = json.loads(text)
    assert data["status"] == "ok" and len(data["episodes"]) == 6


def test_infeasible_plan_exits_1_with_the_explanation(tmp_path):
    late = tmp_path / "late.rmpl"
    late.write_text(Path(MAIN).read_text().replace(":upper-bound 100", ":upper-bound 5"))
    code, text = run("plan", OFFICE, STATE, str(late))
    assert code == EXIT_INFEASIBLE
    assert "the 3 waters need at least 6 s" in text
    assert f"smallest single relaxation: raise the upper bound of main ({late}:2) from 5 to 6" \
        in text
    code, text = run("plan", OFFICE, STATE, str(late), "--json")
    data = json.loads(text)
    assert code == EXIT_INFEASIBLE and data["status"] == "infeasible" and data["conflict"]


def test_a_deadline_missed_only_once_serialised_leads_with_one_sentence(tmp_path):
    tight = tmp_path / "tight.rmpl"
    tight.write_text("""(define-control-program main (robot-1 plant-1 plant-2 plant-3)
  (with-temporal-constraint (simple-temporal :lower-bound 0 :upper-bound 5)
    (parallel (:slack t)
      (move-and-water robot-1 plant-1)
      (move-and-water robot-1 plant-2)
      (move-and-water robot-1 plant-3))))""")
    code, text = run("plan", OFFICE, STATE, str(tight))
    assert code == EXIT_INFEASIBLE
    lines = text.splitlines()
    assert lines[:2] == ["main: infeasible",
                         "3 waters need (location robot-1) at 3 different values, one at a time: "
                         "at least 6.005 s of work in a 5 s window (from 0 s to 5 s after the "
                         "start; short by 1.005 s)"]
    assert lines[2].startswith("why: ")
    # The resource bound counts the waters, the moves that bring the robot and the instants
    # between them: exactly what re-planning pays, as one robot's activities are serial
    # (docs/rmpl.md).
    assert lines[-1] == f"smallest single relaxation: raise the upper bound of main ({tight}:2) " \
        "from 5 to 6.005"
    code, text = run("plan", OFFICE, STATE, str(tight), "--json")
    data = json.loads(text)
    assert code == EXIT_INFEASIBLE and data["status"] == "infeasible"
    assert data["explanation"] == lines[1]
    assert all({"source", "bound", "text"} <= set(item) for item in data["conflict"])
    assert data["relaxation"] == {"source": f"{tight}:2", "bound": "<= 5", "old": 5, "new": 6.005,
                                  "text": lines[-1].split(": ", 1)[1]}
    assert data["details"][0] == lines[2][len("why: "):]


def test_bad_input_exits_2_naming_the_place(tmp_path, capsys):
    bad = tmp_path / "bad.rmpl"
    bad.write_text("(define-control-program main (robot-1)\n  (mvoe robot-1 3))")
    code, _ = run("plan", OFFICE, STATE, str(bad))
    assert code == EXIT_BAD_INPUT
    assert f"{bad}:2:3: error: unknown control program 'mvoe'" in capsys.readouterr().err
    code, _ = run("plan", OFFICE, STATE, MAIN, "--program", "nope")
    assert code == EXIT_BAD_INPUT
    assert "no control program named 'nope'" in capsys.readouterr().err
    code, _ = run("plan", str(tmp_path / "missing.rmpl"))
    assert code == EXIT_BAD_INPUT


def test_network_command(corpus, capsys):
    path = str(corpus / "tpn-bench" / "heatlab" / "uncontrollable51.json")
    code, text = run("network", path)
    assert code == EXIT_OK
    assert "dynamically controllable  no" in text and "why:" in text
    code, text = run("network", path, "--json")
    data = json.loads(text)
    assert (data["consistent"], data["strongly_controllable"],
            data["dynamically_controllable"]) == (True, False, False)
    plain = str(corpus / "tpn-bench" / "cdru" / "test1.tpn")
    data = json.loads(run("network", plain, "--json")[1])
    # No contingent link: controllable exactly when consistent (published as SC and DC).
    assert data["consistent"] is True and data["dynamically_controllable"] is True


def test_network_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text("{")
    code, _ = run("network", str(bad))
    assert code == EXIT_BAD_INPUT
    assert "not valid JSON" in capsys.readouterr().err


def test_controllability_chooses_what_a_plan_with_contingent_durations_must_be(tmp_path):
    bus = tmp_path / "bus.rmpl"
    bus.write_text("""(define-control-program wait-for-bus ()
  (declare (primitive)
    (duration (simple :lower-bound 1 :upper-bound 10) :contingent t)))
(define-control-program main ()
  (with-temporal-constraint (simple-temporal :upper-bound 5)
    (wait-for-bus)))""")
    # The bus may take up to 10 s and main allows 5: a schedule exists (consistent), but none
    # fits every outcome the agent cannot choose, with (dynamic) or without (strong) observing.
    assert run("plan", str(bus), "--controllability", "consistent")[0] == EXIT_OK
    for level in ("strong", "dynamic"):
        code, text = run("plan", str(bus), "--controllability", level)
        assert code == EXIT_INFEASIBLE and "not controllable" in text
    assert run("plan", str(bus))[0] == EXIT_INFEASIBLE   # dynamic is the default
