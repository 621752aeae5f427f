"""-v and -q on every command: -v shows each run-log record as the run goes, -q hides the
notes (tests/pegbot/commands/test_calibration_per_robot.py); the library logs through logging."""

import logging

from pegbot.logs import configure, level_of, note
from tests.conftest import run_pegbot


def test_the_levels_of_each_verbosity():
    assert [level_of(v) for v in (-1, 0, 1, 2, 3)] == [
        logging.ERROR,
        logging.WARNING,
        logging.INFO,
        logging.DEBUG,
        logging.DEBUG,
    ]


def test_a_note_reads_as_the_command_line_says_it(capsys):
    configure(0)
    note("sim", "no calibration for this robot")
    configure(-1)
    note("sim", "hidden")
    err = capsys.readouterr().err
    assert err == "pegbot sim: note: no calibration for this robot\n"


def test_v_shows_each_run_log_record_as_it_is_written(capsys):
    from pegbot.runlog import RunLog

    log = RunLog()
    configure(0)
    log.write("phase_start", phase="search", t=0.0)
    assert capsys.readouterr().err == ""
    configure(1)
    log.write("phase_end", phase="search", t=3.1625, found=True)
    assert capsys.readouterr().err == "pegbot runlog: phase_end phase=search t=3.163 found=True\n"
    configure(0)


def test_v_and_q_together_are_refused():
    both = run_pegbot("fk", "-v", "-q", "0", "0", "0", "0")
    assert both.returncode == 2 and "not allowed with" in both.stderr and "Traceback" not in both.stderr
