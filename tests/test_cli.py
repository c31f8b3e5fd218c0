"""The command line's contract: exit 0 done, 2 refused with one line, 1 a bug with its
traceback in a file (or on the screen with --debug)."""

import pytest

from gaze_autonomy import cli


def _boom(*args, **kwargs):
    raise ZeroDivisionError("float division by zero\nsecond line")


def test_an_unexpected_exception_is_one_line_naming_the_bug_and_the_traceback_file(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("GAZE_AUTONOMY_LOG_DIR", str(tmp_path / "logs"))
    monkeypatch.setattr("gaze_autonomy.recording.io.validate_recording", _boom)
    assert cli.main(["validate", str(tmp_path)]) == cli.EXIT_BUG
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.splitlines()
    assert line.startswith("gaze-autonomy validate: internal error (a bug, please report it): ")
    assert "ZeroDivisionError: float division by zero;" in line
    (report,) = (tmp_path / "logs").iterdir()
    assert str(report) in line
    text = report.read_text()
    assert text.startswith(f"gaze-autonomy validate {tmp_path}\n")
    assert "Traceback (most recent call last)" in text and "_boom" in text
    assert not list((tmp_path / "logs").glob(".*"))  # written atomically: no temp file left


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback_instead(where, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GAZE_AUTONOMY_LOG_DIR", str(tmp_path / "logs"))
    monkeypatch.setattr("gaze_autonomy.recording.io.validate_recording", _boom)
    argv = ["validate", str(tmp_path)]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    assert cli.main(argv) == cli.EXIT_BUG
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "ZeroDivisionError" in err
    assert not (tmp_path / "logs").exists()


def test_a_refused_input_exits_2_with_one_line(tmp_path, capsys):
    assert cli.main(["validate", str(tmp_path / "nope")]) == cli.EXIT_REFUSED
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("gaze-autonomy validate: error: ") and str(tmp_path / "nope") in line


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["no-such-command"], "invalid choice: 'no-such-command'"),
        (["gaze", "rec"], "the following arguments are required: --out"),
        (["gaze", "rec", "--out", "x.csv", "--goas-window", "five"], "invalid int value: 'five'"),
    ],
)
def test_a_refused_option_is_one_line_too(argv, expected, capsys):
    assert cli.main(argv) == cli.EXIT_REFUSED
    (line,) = capsys.readouterr().err.splitlines()
    assert expected in line and line.endswith("--help)")


def test_help_and_version_exit_0(capsys):
    assert cli.main(["--version"]) == 0
    assert cli.main(["validate", "--help"]) == 0
    assert "RECORDING" in capsys.readouterr().out
