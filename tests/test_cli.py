import importlib

from hmpo.cli import COMMANDS, main


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_unknown_command_fails_with_usage(capsys):
    assert main(["no-such-command"]) == 2
    assert "unknown command" in capsys.readouterr().err


def test_every_command_points_at_a_real_function():
    for target, _ in COMMANDS.values():
        module_name, function_name = target.split(":")
        assert callable(getattr(importlib.import_module(module_name), function_name))


def test_a_closed_output_pipe_is_not_a_traceback(tmp_path):
    """`hmpo inspect ... | head`: the reader of our output goes away mid-print."""
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "closed_pipe_command.py").write_text(
        "def run(argv):\n    raise BrokenPipeError(32, 'Broken pipe')\n"
    )
    code = (
        "import sys; from hmpo import cli; "
        "cli.COMMANDS['closed'] = ('closed_pipe_command:run', ''); "
        "sys.exit(cli.main(['closed']))"
    )
    root = Path(__file__).resolve().parents[1]
    env = {"PYTHONPATH": f"{tmp_path}:{root}", "PATH": "/usr/bin:/bin"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr


def test_an_unknown_reader_parameter_is_named(tmp_path, capsys):
    import pytest

    from hmpo.loaders.base import get_reader
    from hmpo.pipeline.cli import main as augment_main

    with pytest.raises(ValueError, match="no parameter nosuch; its parameters: .*strict_labels"):
        get_reader("utkinect", tmp_path, nosuch=1)
    code = augment_main(
        ["--dataset", "utkinect", "--root", str(tmp_path), "--out", str(tmp_path / "out"),
         "--reader-param", "nosuch=1"]
    )  # fmt: skip
    assert code == 2 and "no parameter nosuch" in capsys.readouterr().err
