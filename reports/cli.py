"""``juggle report DERIV [--out DIR]`` (registered in ``pipelines/cli.py``)."""

from __future__ import annotations

from pathlib import Path

import click

from juggle_analysis.io.errors import RecordingFormatError


@click.command("report")
@click.argument("deriv", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Output directory (default: DERIV itself).",
)
def report(deriv: Path, out: Path | None):
    """Redraw tables, figures and report.html from the derivatives DERIV alone.

    The numbers come from DERIV/stats/*.csv and the settings from DERIV/config.toml, both written
    by `juggle run`; nothing is recomputed, so the files are the ones `juggle run` wrote.
    The files and their columns: docs/outputs.md.
    """
    from .build import build_report

    try:
        path = build_report(deriv, out)
    except RecordingFormatError as exc:
        raise click.ClickException(str(exc)) from exc
    click.echo(str(path))
