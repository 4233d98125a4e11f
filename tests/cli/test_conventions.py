"""The command line's conventions: exit codes that tell a refused input from a usage error,
a failed check and a bug; ``-v`` wherever it is typed."""

from __future__ import annotations

import logging

import pytest

from bctscan.cli import main
from bctscan.errors import EXIT_CODES


def test_a_refused_input_is_3_and_one_line(tmp_path, capsys):
    assert main(["store", "verify", "--store", str(tmp_path / "nothing")]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("bctscan store: error:") and len(err.splitlines()) == 1


def test_a_usage_error_is_2():
    with pytest.raises(SystemExit) as exc:
        main(["store", "verify", "--no-such-option"])
    assert exc.value.code == 2


@pytest.fixture
def bare_root_logger():
    """The root logger, with its handlers and level restored after the test."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield root
    for h in root.handlers[:]:
        root.removeHandler(h)
    root.handlers.extend(handlers)
    root.setLevel(level)


def test_verbose_after_the_sub_command(tmp_path, capsys, bare_root_logger):
    bare_root_logger.handlers.clear()  # here: pytest adds its own for the test's call
    assert main(["store", "verify", "--store", str(tmp_path / "nothing"), "-v"]) == 3
    assert bare_root_logger.level == logging.INFO


def test_a_bug_is_70_with_one_line_and_the_traceback_only_with_v(monkeypatch, capsys):
    import bctscan.cli.pattern as pattern

    def broken(args):
        raise ZeroDivisionError("division by zero")

    real_register = pattern.register

    def register(sub):
        real_register(sub)
        sub.choices["pattern"].set_defaults(func=broken)

    monkeypatch.setattr(pattern, "register", register)
    assert main(["pattern", "-o", "x.png"]) == 70
    err = capsys.readouterr().err
    assert (
        "internal error: ZeroDivisionError" in err
        and "Traceback" not in err
        and len(err.strip().splitlines()) == 1
    )
    assert main(["pattern", "-o", "x.png", "-v"]) == 70
    assert "Traceback" in capsys.readouterr().err


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    for code in EXIT_CODES:
        assert f"{code} " in out
