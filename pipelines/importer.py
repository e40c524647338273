"""``juggle import``: a lab's folder, described by a manifest, into a study.

A thin command: the manifest and configuration checks and the writing are
:func:`juggle_analysis.io.importer.import_study`.
"""

from __future__ import annotations

from pathlib import Path

import click


@click.command(name="import")
@click.argument("manifest", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--config",
    "config_file",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Study configuration TOML: [apparatus], [design] and [markers] (lab label = study label).",
)
@click.option(
    "--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path), help="The study folder to create."
)
@click.option("--link", is_flag=True, help="Hard-link the lab's files instead of copying them (same file system).")
@click.option("--force", is_flag=True, help="Replace an existing study at --out whole.")
def import_(manifest, config_file, out, link, force):
    """Build a study in the juggle layout from a lab's own folder.

    \b
    MANIFEST (CSV or TSV, one row per file, paths relative to its folder) says
    which recording each file belongs to; the lab's files are copied (or
    hard-linked) byte for byte under the study's names, with a sidecar per
    recording. Every problem of the manifest is reported at once (row, column,
    what) and nothing is written. The lab's folder is never written to.
    See the README, section "Bringing your lab's recordings in".
    """
    from juggle_analysis.io import RecordingFormatError
    from juggle_analysis.io.importer import import_study

    try:
        summary = import_study(manifest, config_file, out, link=link, force=force)
    except RecordingFormatError as exc:
        raise click.ClickException(str(exc)) from None
    how = "hard-linked" if link else "copied"
    click.echo(f"imported {summary['recordings']} recordings ({summary['files']} files {how}) into {summary['out']}")
