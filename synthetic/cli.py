"""``juggle synth``: write a synthetic study with its ground truth."""

from __future__ import annotations

import tomllib

import click

from .config import load_config
from .study import FolderNotEmptyError, SynthConfigError, write_study


@click.command("synth")
@click.argument("study", type=click.Path(file_okay=False))
@click.option("--subjects", type=click.IntRange(min=1), default=None, help="number of subjects (overrides the config)")
@click.option("--sessions", type=click.IntRange(min=1), default=None, help="sessions per subject")
@click.option("--block-s", "block_s", type=float, default=None, help="seconds per recording (half-block)")
@click.option("--seed", type=int, default=0, show_default=True, help="random seed (same seed, same bytes)")
@click.option(
    "--config",
    "config_file",
    type=click.Path(exists=True, dir_okay=False),
    default=None,
    help="TOML file with [apparatus], [design], [physics], [sensors], [population] tables",
)
@click.option(
    "--jobs", type=click.IntRange(min=1), default=None, help="worker processes, at least 1 (default: all CPUs)"
)
@click.option("--force", is_flag=True, help="write into a non-empty folder, replacing a synthetic study there")
def synth(study, subjects, sessions, block_s, seed, config_file, jobs, force):
    """Write a synthetic study in the layout of docs/formats.md, ground truth in STUDY/truth/.

    STUDY must be new or empty unless --force.
    """
    try:
        cfg = load_config(config_file, subjects=subjects, sessions=sessions, block_s=block_s)
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise click.UsageError(str(exc)) from None
    try:
        write_study(study, cfg, seed, jobs=jobs, force=force)
    except FolderNotEmptyError as exc:
        raise click.ClickException(str(exc)) from None
    except SynthConfigError as exc:
        raise click.UsageError(str(exc)) from None
    d = cfg["design"]
    click.echo(
        f"wrote {study}: {d['subjects']} subjects x {d['sessions']} sessions x "
        f"{2 * len(d['blocks_ms'])} juggling recordings of {d['block_s']} s"
    )
