"""The bad-input tables' shared check: a command refused with exit 2 and one error line."""

from graspdemo.cli import main


def fill(argv, files):
    """``argv`` with ``{name}`` placeholders replaced by the test's files."""
    return [a.format(**files) for a in argv]


def assert_one_refusal_line(command, argv, message, files, capsys):
    """Run ``graspdemo COMMAND ARGV``: exit 2, exactly one stderr line, starting with
    ``graspdemo COMMAND: error: `` and holding ``message``; returns what was captured."""
    assert main([command, *fill(argv, files)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"graspdemo {command}: error: ")
    assert message.format(**files) in lines[0]
    return captured
