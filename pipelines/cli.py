"""The ``juggle`` command line (SPEC §7).

Subcommands are registered by the stage that provides them; a subcommand whose
stage has not been built yet is not listed.
"""

from __future__ import annotations

import click

from juggle_analysis import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="juggle")
def main():
    """juggle-analysis: the bimanual impact-juggling experiment, from recordings to tables and figures."""


@main.command()
@click.option("--out", "out", default="demo_out", show_default=True, help="Output folder.")
def demo(out):
    """Small synthetic study → run → report → validate (not built yet: says so and fails)."""
    raise click.ClickException(
        "the demo needs the synthetic generator and the pipeline, which are not built yet; "
        "today only the file-format layer (juggle_analysis.io) exists")


if __name__ == "__main__":
    main()
