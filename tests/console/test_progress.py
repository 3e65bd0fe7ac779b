"""The progress line of long work (console.progress): what it draws from the engine's records on
a terminal, and that it draws nothing anywhere else. A fake clock, no waiting."""

from __future__ import annotations

import io
import logging

import pytest

from console.progress import PROGRESS_LOGGER, ProgressLine


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _clock(times: list[float]):
    return lambda: times[0]


def test_a_record_is_drawn_at_once_with_the_seconds_so_far_and_erased_at_the_end():
    stream, now = _Terminal(), [100.0]
    # no tick before the block ends: the line is what the records make it
    with ProgressLine(stream, "mission", delay=1e6, clock=_clock(now)) as line:
        logging.getLogger(PROGRESS_LOGGER).info("planning")
        now[0] = 112.4
        logging.getLogger(PROGRESS_LOGGER).info("safe regions: %d, %.0f%% covered", 37, 61.2)
        assert line.text() == "mission: safe regions: 37, 61% covered (12 s)"
    drawn = stream.getvalue().split("\r\x1b[K")
    assert drawn == ["", "mission: planning (0 s)", "mission: safe regions: 37, 61% covered (12 s)",
                     ""]


def test_nothing_is_drawn_on_a_stream_that_is_not_a_terminal():
    stream = io.StringIO()
    with ProgressLine(stream, "mission"):
        logging.getLogger(PROGRESS_LOGGER).info("planning")
    assert stream.getvalue() == ""


def test_the_listener_leaves_the_logger_as_it_found_it():
    logger = logging.getLogger(PROGRESS_LOGGER)
    handlers, level = list(logger.handlers), logger.level
    with ProgressLine(_Terminal(), "x", delay=1e6):
        assert logger.level == logging.INFO
    assert logger.handlers == handlers and logger.level == level
    logger.info("after")   # heard by no one


def test_stop_erases_the_line_and_later_records_draw_nothing():
    stream = _Terminal()
    with ProgressLine(stream, "mission", delay=1e6) as line:
        logging.getLogger(PROGRESS_LOGGER).info("trajectory")
        line.stop()
        logging.getLogger(PROGRESS_LOGGER).info("execution")
    assert "execution" not in stream.getvalue()
    assert stream.getvalue().endswith("\r\x1b[K")


def test_work_that_says_nothing_is_shown_as_working_with_the_label_cut_to_the_width(monkeypatch):
    monkeypatch.setenv("COLUMNS", "20")
    stream = _Terminal()
    with ProgressLine(stream, "a long label of a command", delay=1e6) as line:
        line.report("")
    assert "\r\x1b[Ka long label of a c" in stream.getvalue()   # 19 columns: no wrap
    assert line.text().endswith("working (0 s)")


@pytest.mark.slow
def test_the_engine_says_each_stage_of_a_mission_and_the_covers_count(caplog, coarse_office_file,
                                                                       tmp_path, monkeypatch):
    """The records the line shows come from the engine: a mission's stages in order, and the
    regions of a cover as it grows (a cache of its own, so that the cover is computed here)."""
    from grammar.command import parse_mission
    from engine.session import Session, Stage

    monkeypatch.setenv("GROUNDPLAN_CACHE", str(tmp_path / "cache"))
    caplog.set_level(logging.INFO, logger=PROGRESS_LOGGER)
    Session(str(coarse_office_file)).mission(
        parse_mission('["robot", "move-and-water", "plant", "hallway", (0,3600)]'),
        out=tmp_path / "run", until=Stage.REGIONS)
    said = [r.getMessage() for r in caplog.records if r.name == PROGRESS_LOGGER]
    stages = [s for s in said if not s.startswith("safe regions:")]
    assert stages == ["verifying and grounding", "planning", "the executive model",
                      "safe regions"]
    counts = [s for s in said if s.startswith("safe regions:")]
    assert counts[0].startswith("safe regions: 1, ") and len(counts) > 10
    assert said.index(counts[0]) > said.index("safe regions")
