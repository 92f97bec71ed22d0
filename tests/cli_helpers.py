"""Helpers shared by the command-line tests: run ``main`` in-process, check usage errors."""

from __future__ import annotations

from edubot_opt.cli.main import EXIT_USAGE, main


def run(capsys, *argv):
    """``(exit code, stdout, stderr)`` of ``edubot-opt ARGV`` run in this process."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_usage_error(code, out, err, *fragments):
    """Check a user mistake: exit 2, empty stdout, one stderr line naming ``fragments``."""
    assert code == EXIT_USAGE, err
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("edubot-opt: error: ")
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], lines[0]
