"""The `hypercave` command line: every sub-command registers and answers --help."""

import subprocess
import sys

import pytest

from hypercave.cli import build_parser, command_modules, main


def test_every_command_module_has_help_and_run():
    modules = command_modules()
    assert modules, "no sub-commands found"
    for module in modules:
        assert isinstance(module.HELP, str) and module.HELP
        assert callable(module.add_arguments) and callable(module.run)


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


@pytest.mark.parametrize("name", [m.__name__.rsplit(".", 1)[1] for m in command_modules()])
def test_subcommand_help_exits_zero(name):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([name.replace("_", "-"), "--help"])
    assert exc.value.code == 0


def test_console_entry_runs_as_module():
    out = subprocess.run([sys.executable, "-m", "hypercave", "--version"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.startswith("hypercave ")


@pytest.mark.parametrize("text", ["1,2", "a,b,c", "nan,0,0", "0,inf,0"])
def test_a_bad_transmitter_position_is_refused_with_its_form(text):
    from hypercave.commands._transmitter import transmitter_transform

    with pytest.raises(ValueError, match="expected X,Y,Z in metres"):
        transmitter_transform(text)


def test_a_transmitter_position_moves_the_transform():
    from hypercave.commands._transmitter import transmitter_transform

    assert list(transmitter_transform("0,1.5,-1").translation_m) == [0.0, 1.5, -1.0]
