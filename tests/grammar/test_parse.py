"""One test per RMPL construct: the text reads as the AST the engine expects, spans included."""

from __future__ import annotations

import pytest

from grammar import ast
from grammar.errors import RMPLSyntaxError
from grammar.parse import parse, parse_file


def only(text: str):
    (form,) = parse(text, "t.rmpl").forms
    return form


def body(text: str) -> ast.Body:
    return only(f"(define-control-program p () {text})").body


def test_defpackage_and_in_package_accept_every_spelling_of_a_name():
    forms = parse('(defpackage #:office (:use #:cl :common-lisp))\n(in-package #:office)\n'
                  '(in-package :office) (in-package office) (in-package "office")').forms
    assert forms[0] == ast.DefPackage("office", (ast.PackageOption(
        "use", (ast.Uninterned("cl"), ast.Keyword("common-lisp"))),))
    assert all(f == ast.InPackage("office") for f in forms[1:])


def test_defclass_with_every_slot_option_and_superclasses():
    form = only("""(defclass plant (thing living)
      ((watered :initform nil :initarg :watered :type boolean :accessor watered
                :documentation "watered?")
       (kind :type (member fern :cactus 3))
       (location)
       height)
      (:documentation "a plant"))""")
    assert form.name == "plant" and form.superclasses == ("thing", "living")
    watered, kind, location, height = form.slots
    assert watered == ast.Slot("watered", ast.Boolean(False), "watered",
                               ast.SymbolType("boolean"), "watered", "watered?")
    assert kind.type == ast.MemberType((ast.Variable("fern"), ast.Keyword("cactus"),
                                        ast.Integer(3)))
    assert location == ast.Slot("location") and height == ast.Slot("height")
    assert form.options == (ast.ClassOption("documentation", ast.String("a plant")),)


def test_primitive_with_clauses_inside_declare():
    form = only("""(define-control-program start ()
      (declare (primitive)
        (duration (simple :lower-bound 1 :upper-bound 600
                          :min-observation-delay 5 :max-observation-delay 10)
                  :contingent t)))""")
    assert form.is_primitive
    assert form.body.duration == ast.Duration(1, 600, 5, 10, contingent=True)
    assert form.body.requires is None and form.body.effect is None


def test_primitive_with_clauses_after_declare_as_the_thesis_writes_them():
    form = only("""(define-control-program water (robot plant)
      (declare (primitive)
        (requires (over :all (= (location robot) (location plant)))))
      (effect (at :end (= (watered plant) t)))
      (duration (simple :lower-bound 2 :upper-bound 5)))""")
    location = lambda name: ast.Application("location", (ast.Variable(name),))  # noqa: E731
    assert form.parameters == ("robot", "plant")
    assert form.body.requires == ast.Timed(ast.When.OVER_ALL,
                                           ast.Equality(location("robot"), location("plant")))
    assert form.body.effect == ast.Timed(ast.When.AT_END, ast.Equality(
        ast.Application("watered", (ast.Variable("plant"),)), ast.Boolean(True)))
    assert form.body.duration == ast.Duration(2, 5)


def test_conditions_nest():
    form = only("""(define-control-program p (a b)
      (declare (primitive)
        (requires (and (at :start (not (= (x a) 1)))
                       (or (= (y a) (y b)) (= (z b) :red))
                       (and)))))""")
    conjunction = form.body.requires
    assert isinstance(conjunction, ast.Conjunction) and len(conjunction.items) == 3
    start, either, empty = conjunction.items
    assert start.when is ast.When.AT_START and isinstance(start.condition, ast.Negation)
    assert isinstance(either, ast.Disjunction) and either.items[1].right == ast.Keyword("red")
    assert empty == ast.Conjunction(())


def test_call_with_expression_arguments():
    assert body("(move robot (location plant))") == ast.Call("move", (
        ast.Variable("robot"), ast.Application("location", (ast.Variable("plant"),))))


@pytest.mark.parametrize("option, slack", [("", None), ("(:slack t)", True),
                                           ("(:slack nil)", False)])
def test_sequence_and_parallel_with_their_slack_option(option, slack):
    assert body(f"(sequence {option} (a) (b))") == ast.Sequence(
        (ast.Call("a", ()), ast.Call("b", ())), slack)
    assert body(f"(parallel {option} (a) (b))") == ast.Parallel(
        (ast.Call("a", ()), ast.Call("b", ())), slack)


def test_choose_with_plain_and_with_choice_alternatives():
    choose = body("""(choose
        (drive)
        (with-choice :reward 5 :guard (= (weather) :dry) (walk))
        (with-choice (fly)))""")
    plain, guarded, wrapped = choose.alternatives
    assert plain == ast.Alternative(ast.Call("drive", ()))
    assert guarded.reward == 5 and guarded.guard == ast.Equality(
        ast.Application("weather", ()), ast.Keyword("dry"))
    assert wrapped == ast.Alternative(ast.Call("fly", ()))


def test_with_temporal_constraint_and_delay():
    form = body("""(with-temporal-constraint (simple-temporal :upper-bound 2400)
        (sequence (delay (simple :lower-bound 1 :upper-bound 2.5)) (a)))""")
    assert form.lower is None and form.upper == 2400
    assert form.body.steps[0] == ast.Delay(ast.Duration(1, 2.5))


def test_docstring_of_a_control_program():
    form = only('(define-control-program p (r) "Does \\"it\\"." (a r))')
    assert form.documentation == 'Does "it".' and form.body == ast.Call("a", (ast.Variable("r"),))


def test_initial_state_with_64_bit_place_ids():
    form = only("""(define-initial-state start-state ()
      (:objects
        (plant-1 (make-instance 'plant :location 8070450532247991688))
        (robot-1 (make-instance 'robot :id 1 :location 5774839202384754346 :name "r1"))))""")
    plant, robot = form.objects
    assert plant == ast.ObjectDefinition("plant-1", "plant", (
        ast.InitArg("location", ast.Integer(8070450532247991688)),))
    assert plant.initargs[0].value.value == 8070450532247991688
    assert [a.name for a in robot.initargs] == ["id", "location", "name"]


@pytest.mark.parametrize("text, value", [
    ("t", ast.Boolean(True)), ("nil", ast.Boolean(False)),
    ("-17", ast.Integer(-17)), ("+4", ast.Integer(4)),
    ("123456789012345678901234567890", ast.Integer(123456789012345678901234567890)),
    ("2.5", ast.Float(2.5)), ("-.5", ast.Float(-0.5)), ("1e3", ast.Float(1000.0)),
    ("6.02E23", ast.Float(6.02e23)),
    ('"a\\\\b\\"c\nd"', ast.String('a\\b"c\nd')),
    (":red", ast.Keyword("red")), ("'plant", ast.Quoted("plant")),
    ("#:pkg", ast.Uninterned("pkg")), ("plant-1", ast.Variable("plant-1")),
    ("1st", ast.Variable("1st")), ("-", ast.Variable("-")),
])
def test_literals(text, value):
    assert body(f"(f {text})").arguments == (value,)


def test_an_integer_longer_than_pythons_digit_guard_survives():
    digits = "9" * 5000
    (argument,) = body(f"(f {digits})").arguments
    assert argument.value == 10**5000 - 1


def test_comments_of_both_kinds_are_ignored():
    text = """; a line comment
    #| a block
       comment (with parentheses) |#
    (defclass a () ()) ; trailing"""
    assert parse(text).forms == (ast.DefClass("a", (), ()),)


def test_form_words_are_names_where_no_form_can_stand():
    form = only("(define-control-program sequence (duration and) (f duration and))")
    assert form.name == "sequence" and form.parameters == ("duration", "and")


def test_a_form_word_is_only_a_whole_word():
    with pytest.raises(RMPLSyntaxError, match="unknown top-level form defclassx"):
        parse("(defclassx a () ())")
    assert body("(sequencer a)") == ast.Call("sequencer", (ast.Variable("a"),))


def test_spans_point_at_the_source():
    form = only("(define-control-program p ()\n  (sequence\n    (move r (location x))))")
    call = form.body.steps[0]
    assert (call.span.line, call.span.column, call.span.end_line, call.span.end_column) == (
        3, 5, 3, 26)
    assert str(call.arguments[1].span) == "t.rmpl:3:13"
    assert str(form.span) == "t.rmpl:1:1" and form.span.end_line == 3


def test_spans_do_not_take_part_in_equality():
    assert parse("(defclass a () ())", "x") == parse("\n\n  (defclass   a ()\n ())", "y")


def test_an_empty_file_is_an_empty_program():
    assert parse("").forms == () and parse("  ; nothing\n").forms == ()


def test_parse_file_reads_utf8_and_names_the_file(tmp_path):
    path = tmp_path / "d.rmpl"
    path.write_text('(defclass café () ((nom :documentation "été")))', encoding="utf-8")
    program = parse_file(path)
    assert program.file == str(path) and program.classes[0].name == "café"


def test_parse_file_reports_bytes_that_are_not_utf8(tmp_path):
    path = tmp_path / "bad.rmpl"
    path.write_bytes(b"(defclass a ()\n  ((b :documentation \"\xff\")))")
    with pytest.raises(RMPLSyntaxError) as caught:
        parse_file(path)
    assert (caught.value.line, caught.value.column) == (2, 23)
    assert "not UTF-8" in caught.value.message


def test_program_views():
    program = parse("(defclass a () ()) (define-control-program p () (declare (primitive)))"
                    "(define-control-program main () (p)) (define-initial-state s () (:objects))")
    assert [c.name for c in program.classes] == ["a"]
    assert [p.name for p in program.control_programs] == ["p", "main"]
    assert [s.name for s in program.initial_states] == ["s"]


def test_to_data_is_json_ready():
    import json

    data = ast.to_data(parse("(define-control-program p (r) (f r 8070450532247991688))", "f.rmpl"))
    text = json.dumps(data)
    assert "8070450532247991688" in text
    call = data["forms"][0]["body"]
    assert call["form"] == "Call" and call["span"]["line"] == 1 and call["span"]["file"] == "f.rmpl"


def test_rmpl_lark_loads_in_lark_as_it_is():
    from lark import Lark

    from grammar.parse import GRAMMAR

    stock = Lark(GRAMMAR.read_text(encoding="utf-8"), parser="lalr", lexer="contextual",
                 propagate_positions=True)
    tree = stock.parse("(define-control-program wait () (delay (simple :lower-bound 1)))")
    assert tree.data == "start" and tree.children[0].data == "control_program"


def test_the_parser_lexes_with_the_one_token_table():
    from lark import Lark

    from grammar.parse import GRAMMAR
    from grammar.symbols import TERMINALS, Word, terminal_name

    terminals = {t.name: t for t in Lark(GRAMMAR.read_text(encoding="utf-8"),
                                         parser="lalr").terminals}
    for entry in TERMINALS:
        # Lark reads a "\n" in a pattern as the newline itself: the same regular expression.
        assert terminals[entry.name].pattern.value.replace("\n", "\\n") == entry.pattern
        assert terminals[entry.name].priority == (entry.priority or 0)
    for word in Word:
        assert terminals[terminal_name(word)].pattern.value == word.value


@pytest.mark.parametrize("text, forms", [
    # ``duration`` and ``sequence`` as a parameter and an argument, not forms
    ("(define-control-program p (duration sequence)\n  (move duration sequence))",
     (ast.ControlProgram("p", ("duration", "sequence"), ast.Call(
         "move", (ast.Variable("duration"), ast.Variable("sequence")))),)),
    # ``defclass`` as a slot without options, beside one with an initform
    ("(defclass thing () ((simple :initform 5) defclass))",
     (ast.DefClass("thing", (), (ast.Slot("simple", initform=ast.Integer(5)),
                                 ast.Slot("defclass"))),)),
])
def test_form_words_stay_names_where_the_parser_cannot_take_them(text, forms):
    assert parse(text).forms == forms


def test_a_form_word_is_a_whole_token():
    with pytest.raises(RMPLSyntaxError, match="unknown top-level form defclassx"):
        parse("(defclassx thing () ())")
