"""The `juggle` console command."""

from click.testing import CliRunner
from juggle.pipelines.cli import main

from juggle_analysis import __version__


def test_help_and_version():
    runner = CliRunner()
    res = runner.invoke(main, ["--help"])
    assert res.exit_code == 0 and "juggle" in res.output.lower()
    res = runner.invoke(main, ["--version"])
    assert res.exit_code == 0 and __version__ in res.output
