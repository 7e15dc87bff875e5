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
    from hmpo.pipeline.augment_command import main as augment_main

    with pytest.raises(ValueError, match="no parameter nosuch; its parameters: .*strict_labels"):
        get_reader("utkinect", tmp_path, nosuch=1)
    code = augment_main(
        ["--dataset", "utkinect", "--root", str(tmp_path), "--out", str(tmp_path / "out"),
         "--set", "reader.nosuch=1"]
    )  # fmt: skip
    assert code == 2 and "no parameter nosuch" in capsys.readouterr().err


def test_a_bad_set_names_the_flag_and_the_text(capsys):
    import pytest

    from hmpo.models.train import build_parser as train_parser
    from hmpo.pipeline.augment_command import build_parser as augment_parser

    for parser, text, expected in (
        (train_parser(), "train.epochs", "argument --set: expected KEY=VALUE, got 'train.epochs'"),
        (augment_parser(), "fps=6", "argument --set: expected reader.KEY=VALUE, got 'fps=6'"),
    ):
        with pytest.raises(SystemExit) as stop:
            parser.parse_args(["--set", text])
        assert stop.value.code == 2 and expected in capsys.readouterr().err
    args = augment_parser().parse_args(["--set", "reader.fps=6", "--set", "reader.scenes=[1]"])
    assert args.set == [("fps", 6), ("scenes", [1])]


def test_a_renamed_flag_works_one_release_and_says_the_new_spelling(tmp_path, capsys):
    from hmpo.loaders.inspect import main as inspect_main
    from hmpo.pipeline.augment_command import build_parser as augment_parser
    from hmpo.pipeline.augment_command import main as augment_main

    parser = augment_parser()
    usage = parser.format_help()
    assert "--reader-param" not in usage and "reader.KEY=VALUE" in usage
    args = parser.parse_args(["--reader-param", "x_right=false", "--set", "reader.fps=6"])
    assert args.set == [("x_right", False), ("fps", 6)]
    assert capsys.readouterr().err == (
        "hmpo augment: --reader-param is deprecated; write --set reader.x_right=false\n"
    )
    code = augment_main(["--dataset", "utkinect", "--root", str(tmp_path), "--out",
                         str(tmp_path / "out"), "--reader-param", "nosuch=1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "write --set reader.nosuch=1" in err and "no parameter nosuch" in err
    assert inspect_main(["--dataset", "utkinect", "--root", str(tmp_path), "--param", "fps=6"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "hmpo inspect: --param is deprecated; write --set reader.fps=6"
    ]
