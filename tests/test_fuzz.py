"""No internal error on any input: mutations of the shipped RMPL, scene-graph JSON, vehicles YAML
and session files, each given to the command that reads it, must end in exit 0, 1 or 2 with a
typed message, never exit 3 or an ``internal error`` line.

``GROUNDPLAN_FUZZ_EXAMPLES`` sets how many inputs each kind gets (default 40: about a minute
in the suite); a long run is the same test with a large number. Every input's exit code is
counted, and the counts are printed at the end of the run (``-s``) for the record; with
``GROUNDPLAN_FUZZ_LOG=FILE`` each input also appends its kind and exit code to FILE as it ends.
"""

from __future__ import annotations

import collections
import copy
import io
import json
import os
import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from console.cli import EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_OK, main
from console.replay import parse_transcript
from grammar.command import CommandSyntaxError, Verb, parse_command

REPOSITORY = Path(__file__).resolve().parent.parent
EXAMPLES = int(os.environ.get("GROUNDPLAN_FUZZ_EXAMPLES", "40"))
CORPUS_DSG = Path(os.environ.get("GROUNDPLAN_CORPUS", "/nonexistent")) / "dsg"

RMPL_SEEDS = [REPOSITORY / "engine/scene/worlds/office/domain.rmpl",
              *sorted((REPOSITORY / "tests/grammar/golden/emit").glob("*.rmpl"))]
VEHICLE_SEEDS = [REPOSITORY / "engine/scene/worlds/office/vehicles.yaml",
                 REPOSITORY / "sessions/building45-vehicles.yaml"]
SESSION_SEEDS = [REPOSITORY / "sessions/errors.session",
                 REPOSITORY / "sessions/trashcan-rejected.session"]
DSG_SEED = CORPUS_DSG / "omniplanner_b45_clip_final_connected_rooms_and_labelspace.json"

# The verbs whose work is the pipeline's (minutes under load): a mutated session keeps them out.
_PIPELINE = {Verb.MISSION, Verb.VERIFY, Verb.PLAN, Verb.EXECUTE, Verb.STEP, Verb.RUN,
             Verb.RESUME, Verb.MAP, Verb.EXPORT, Verb.SHOW, Verb.EXPLAIN}

COUNTS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)

_ALPHABET = b'()"\':;#|\\\n\t .-+eE0123456789abz\xff\xc3\x80'


@st.composite
def mutated(draw, seeds: list[Path]) -> bytes:
    """A seed's bytes with 1 to 6 edits: deletions, duplications, insertions, flips, a cut."""
    data = bytearray(seeds[draw(st.integers(0, len(seeds) - 1))].read_bytes())
    for _ in range(draw(st.integers(1, 6))):
        at = draw(st.integers(0, len(data)))
        length = draw(st.integers(0, 40))
        edit = draw(st.sampled_from(["delete", "duplicate", "insert", "flip", "cut"]))
        if edit == "delete":
            del data[at:at + length]
        elif edit == "duplicate":
            data[at:at] = data[at:at + length] * draw(st.integers(1, 3))
        elif edit == "insert":
            data[at:at] = bytes(draw(st.lists(st.sampled_from(_ALPHABET), max_size=length)))
        elif edit == "flip" and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif edit == "cut":
            del data[at:]
    return bytes(data)


def _weird(rng: random.Random):
    return rng.choice([None, -1, 0, 2**70, 1e308, float("nan"), "", "\x00x",
                       [], {}, [1, 2], {"a": 1}, True, "R(1)", -(2**63)])


def _mutate_json(document, rng: random.Random, edits: int):
    """Replace, delete or retype values at random places of a JSON document."""
    for _ in range(edits):
        node = document
        path = []
        while isinstance(node, (dict, list)) and node and rng.random() < 0.8:
            key = rng.choice(list(node)) if isinstance(node, dict) else rng.randrange(len(node))
            path.append((node, key))
            node = node[key]
        if not path:
            continue
        parent, key = path[-1]
        if rng.random() < 0.3:
            del parent[key]
        else:
            parent[key] = _weird(rng)
    return document


def _run(kind: str, argv: list[str]) -> None:
    out = io.StringIO()
    code = main(argv, out=out)
    COUNTS[kind][code] += 1
    text = out.getvalue()
    internal = "internal error" in text
    if internal:
        COUNTS[kind]["internal"] += 1
    if os.environ.get("GROUNDPLAN_FUZZ_LOG"):
        with open(os.environ["GROUNDPLAN_FUZZ_LOG"], "a", encoding="utf-8") as log:
            log.write(f"{kind} {code} {'internal' if internal else 'typed'}\n")
    assert code in (EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT), (argv, text[-2000:])
    assert "internal error" not in text, (argv, text[-2000:])


def _fuzz(**kwargs):
    return settings(max_examples=EXAMPLES, database=None, deadline=None,
                    suppress_health_check=list(HealthCheck), **kwargs)


pytestmark = pytest.mark.slow


@_fuzz()
@given(data=mutated(RMPL_SEEDS), flag=st.sampled_from(["--json", "--emit", ""]))
def test_rmpl_mutants_parse_or_say_where_not(tmp_path_factory, data, flag, capsys):
    path = tmp_path_factory.mktemp("rmpl") / "m.rmpl"
    path.write_bytes(data)
    _run("rmpl", ["parse", str(path), *([flag] if flag else [])])
    capsys.readouterr()


@_fuzz()
@given(data=mutated(VEHICLE_SEEDS))
def test_vehicles_mutants_load_or_say_where_not(tmp_path_factory, data, capsys):
    folder = tmp_path_factory.mktemp("vehicles")
    (folder / "v.yaml").write_bytes(data)
    (folder / "t.session").write_text("> load vehicles v.yaml\n")
    _run("vehicles", ["replay", str(folder / "t.session")])
    capsys.readouterr()


def _cheap(data: bytes) -> bytes:
    """The session with every command that would run the pipeline replaced by ``help``."""
    try:
        steps = parse_transcript(data.decode("utf-8")).steps
    except (UnicodeDecodeError, ValueError):
        return data
    lines = data.split(b"\n")
    for step in steps:
        try:
            verb = parse_command(step.command).verb
        except (CommandSyntaxError, ValueError):
            continue
        if verb in _PIPELINE or (verb is Verb.LOAD and "world" in step.command):
            lines[step.line - 1] = b"> help"
    return b"\n".join(lines)


@_fuzz()
@given(data=mutated(SESSION_SEEDS), check=st.booleans())
def test_session_mutants_replay_or_say_where_not(tmp_path_factory, data, check, capsys):
    path = tmp_path_factory.mktemp("session") / "m.session"
    path.write_bytes(_cheap(data))
    _run("session", ["replay", str(path), *(["--check"] if check else [])])
    capsys.readouterr()


@pytest.mark.skipif(not DSG_SEED.is_file(), reason="needs GROUNDPLAN_CORPUS (real DSG files)")
@_fuzz()
@given(seed=st.integers(0, 2**32), edits=st.integers(1, 8), raw=mutated([DSG_SEED]),
       as_bytes=st.booleans())
def test_scene_graph_mutants_load_or_say_why_not(tmp_path_factory, seed, edits, raw, as_bytes,
                                                capsys):
    path = tmp_path_factory.mktemp("dsg") / "m.json"
    if as_bytes:
        path.write_bytes(raw)
    else:
        document = copy.deepcopy(_seed_document())
        text = json.dumps(_mutate_json(document, random.Random(seed), edits))
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _run("dsg", ["world", str(path), "--json"])
    capsys.readouterr()


_DOCUMENT: list[dict] = []


def _seed_document() -> dict:
    if not _DOCUMENT:
        _DOCUMENT.append(json.loads(DSG_SEED.read_text(encoding="utf-8")))
    return _DOCUMENT[0]


def teardown_module() -> None:
    for kind, counter in sorted(COUNTS.items()):
        print(f"\nfuzz {kind}: {sum(v for k, v in counter.items() if k != 'internal')} inputs, "
              f"exit codes {dict(sorted((k, v) for k, v in counter.items() if k != 'internal'))}, "
              f"internal errors {counter['internal']}")


# ---------------------------------------------------------------- shapes the sweep found


def test_a_mission_over_places_all_at_nan_is_bad_input_naming_them(coarse_office_file, tmp_path,
                                                                   capsys):
    import numpy as np
    import spark_dsg

    graph = spark_dsg.DynamicSceneGraph.load(str(coarse_office_file))
    places = [node for layer in [*graph.layers, *graph.layer_partitions] if layer.id == 3
              for node in layer.nodes]
    for node in places:
        node.attributes.position = np.full(3, np.nan)
    path = tmp_path / "nan-places.sparkdsg"
    graph.save(str(path))
    reread = spark_dsg.DynamicSceneGraph.load(str(path))   # the file holds what we meant
    assert all(np.isnan(n.attributes.position).all() for layer in reread.layers
               if layer.id == 3 for n in layer.nodes)
    out = io.StringIO()
    code = main(["mission", '["robot", "move-and-water", "plant", "hallway", (0,3600)]',
                 "--world", str(path), "--out", str(tmp_path / "run")], out=out)
    assert code == EXIT_BAD_INPUT
    assert f"its {len(places)} places have no finite position" in capsys.readouterr().err


@pytest.mark.skipif(not DSG_SEED.is_file(), reason="needs GROUNDPLAN_CORPUS (real DSG files)")
def test_a_scene_graph_with_a_broken_labelspace_is_bad_input_naming_it(tmp_path, capsys):
    document = copy.deepcopy(_seed_document())
    document["metadata"]["labelspaces"]["_l2p0"][1] = [1]     # a label with no name
    path = tmp_path / "broken-labels.json"
    path.write_text(json.dumps(document))
    assert main(["world", str(path)], out=io.StringIO()) == EXIT_BAD_INPUT
    assert (f"{path}: the labelspace of layer 2 partition 0 in its metadata cannot be read"
            in capsys.readouterr().err)


def test_a_mission_over_more_targets_than_the_limit_is_refused_up_front(coarse_office_file,
                                                                       tmp_path, capsys,
                                                                       monkeypatch):
    from engine.grounding import ground

    command = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'
    out = io.StringIO()
    code = main(["query", "plants in hallway?", "--world", str(coarse_office_file), "--json"],
                out=out)
    assert code == EXIT_OK
    count = len(json.loads(out.getvalue())["objects"])    # the targets, counted by the query
    monkeypatch.setattr(ground, "MAX_TARGETS", count - 1)
    code = main(["mission", command, "--world", str(coarse_office_file),
                 "--out", str(tmp_path / "run")], out=io.StringIO())
    assert code == EXIT_BAD_INPUT
    assert (f"the mission names {count} targets; one mission grounds at most {count - 1}"
            in capsys.readouterr().err)
