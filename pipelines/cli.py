"""The ``juggle`` command line: ``run``, ``validate``, ``demo``, ``synth``, ``report``, ``import``, ``bids``, ``power``.

``synth`` (``juggle.synthetic.cli.synth``), ``report`` (``juggle.reports.cli.report``) and
``import`` (``juggle.pipelines.importer.import_``) are imported on first use, so that
``juggle --help`` and ``juggle run`` start quickly.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
from pathlib import Path

import click

LAZY = {
    "synth": ("juggle.synthetic.cli", "synth"),
    "report": ("juggle.reports.cli", "report"),
    "import": ("juggle.pipelines.importer", "import_"),
}


def _version() -> str:
    from juggle_analysis import __version__

    return __version__


class JuggleGroup(click.Group):
    """A click group that imports ``synth``, ``report`` and ``import`` on first use (they pull in matplotlib,
    scipy and the generator: ``juggle --help`` and ``juggle run`` start without them)."""

    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(LAZY))

    def get_command(self, ctx, name):
        if name in LAZY:
            import importlib

            module, attr = LAZY[name]
            return getattr(importlib.import_module(module), attr)
        return super().get_command(ctx, name)


def _print_version(ctx, param, value):
    if value and not ctx.resilient_parsing:
        click.echo(f"juggle {_version()}")
        ctx.exit(0)


@click.group(cls=JuggleGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_version,
    help="Show the version (juggle_analysis.__version__) and exit.",
)
def main():
    """juggle-analysis: bimanual impact juggling (Ronsse thesis, Chapter 8 + Appendix C).

    \b
    Typical use:
      juggle synth STUDY --subjects 3 --sessions 1 --block-s 30
      juggle run STUDY --out DERIV --jobs 4
      juggle validate STUDY DERIV
      juggle demo --out /tmp/juggle-demo
    """


def default_deriv(study: Path) -> Path:
    """Default output folder: ``<STUDY>-derivatives`` beside the study (STUDY itself is read-only)."""
    study = Path(study).resolve()
    return study.parent / f"{study.name}-derivatives"


def _setup_logging(deriv: Path, name: str, verbose: bool) -> Path:
    deriv.mkdir(parents=True, exist_ok=True)
    logfile = deriv / name
    root = logging.getLogger("juggle")
    root.setLevel(logging.DEBUG)
    for h in list(root.handlers):
        root.removeHandler(h)
        h.close()
    fh = logging.FileHandler(logfile, mode="a", encoding="utf-8")
    fh.setLevel(logging.DEBUG)
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(fh)
    if verbose:
        sh = logging.StreamHandler(sys.stderr)
        sh.setLevel(logging.INFO)
        sh.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
        root.addHandler(sh)
    root.propagate = False
    return logfile


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: workers stopped, finished tasks kept, exit status 143."""

    exit_code = 128 + signal.SIGTERM


def _terminate_as_interrupt() -> None:
    """Turn SIGTERM into :class:`Terminated` so a terminated run stops its workers and cleans up."""

    def handler(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)


@main.command()
@click.argument("study", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    "deriv",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Derivatives folder (default: STUDY-derivatives beside the study; never inside STUDY).",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="TOML file of analysis settings on top of the defaults (see --show-config).",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Parallel local worker processes for the per-session/per-recording work (default: CPU cores).",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Send the per-recording work to this Dask distributed scheduler (e.g. tcp://host:8786).",
)
@click.option("--dry-run", is_flag=True, help="List what would be computed and why, compute nothing.")
@click.option("--retry-failed", is_flag=True, help="Recompute failed tasks even when their inputs are unchanged.")
@click.option("--rehash", is_flag=True, help="Re-read every input file for its checksum (ignore the size/mtime memo).")
@click.option(
    "--skip",
    multiple=True,
    metavar="STAGE",
    help="Leave a study-level stage out of this run (repeatable), e.g. --skip report.",
)
@click.option("--no-progress", is_flag=True, help="No progress bars.")
@click.option(
    "--show-config",
    is_flag=True,
    help="Print the configuration (defaults + --config) as TOML, every key documented, then exit;"
    " the output is a valid --config file.",
)
@click.option("-v", "--verbose", is_flag=True, help="Also log to the terminal.")
def run(
    study, deriv, config_file, jobs, scheduler, dry_run, retry_failed, rehash, skip, no_progress, show_config, verbose
):
    """Run the whole analysis of STUDY into DERIV (cached; the files: docs/outputs.md).

    \b
    Every stage's result is cached under DERIV/cache, keyed by the bytes of its
    input files, the configuration values it uses and the code version: a re-run
    recomputes only what changed (--dry-run says what and why). STUDY is never
    written to. A failed recording is listed in DERIV/recordings.csv and the run
    goes on; the exit status is 1 when anything failed. Log: DERIV/juggle_run.log.

    \b
    Scaling out on Dask (the workers need this package importable and STUDY
    readable at the same path, e.g. a shared file system; they send their
    results back, only this process writes DERIV):
      dask scheduler                      # prints tcp://HOST:8786
      dask worker tcp://HOST:8786 --nworkers 4 --nthreads 1
      juggle run STUDY --out DERIV --scheduler tcp://HOST:8786
    """
    from . import config as C
    from .pipeline import build_pipeline, run_pipeline, skip_stages

    try:
        cfg = C.load_config(config_file)
    except C.ConfigError as exc:
        raise click.ClickException(str(exc)) from None
    if show_config:
        click.echo(cfg.to_toml(), nl=False)
        return
    deriv = (deriv or default_deriv(study)).resolve()
    study = study.resolve()
    if deriv == study or study in deriv.parents:
        raise click.ClickException(f"--out {deriv} is inside the study {study}: STUDY is read-only")
    from .cache import CACHE_DIRNAME

    cache_dir = deriv / CACHE_DIRNAME
    if study == cache_dir or cache_dir in study.parents:
        raise click.ClickException(
            f"the study {study} is inside {cache_dir}, where the run keeps its cache: STUDY is read-only; "
            "choose another --out"
        )
    _terminate_as_interrupt()
    logfile = _setup_logging(deriv, "juggle_run.log", verbose)
    log = logging.getLogger("juggle.cli")
    log.info(
        "juggle %s run %s --out %s (config %s, jobs %s, scheduler %s)",
        _version(),
        study,
        deriv,
        cfg.source,
        jobs,
        scheduler,
    )
    try:
        pipe = build_pipeline(study, deriv, cfg)
    except Exception as exc:  # a study that cannot be indexed at all
        log.exception("cannot build the pipeline")
        raise click.ClickException(f"{exc}") from None
    if dry_run:
        try:
            skip_stages(pipe, skip)
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
        runner = pipe.runner(retry_failed=retry_failed, rehash=rehash, progress=False)
        plan = runner.plan()
        todo = [st for st in plan if st.status != "cached"]
        click.echo(f"{len(todo)} of {len(plan)} tasks would be computed:")
        for st in todo:
            click.echo(f"  {st.task.id:60s} {st.reason}")
        if not todo:
            click.echo("  (nothing: everything is up to date)")
        return
    t0 = time.perf_counter()
    try:
        summary = run_pipeline(
            pipe,
            jobs=jobs,
            scheduler=scheduler,
            retry_failed=retry_failed,
            rehash=rehash,
            progress=not no_progress,
            skip=skip,
        )
    except (ValueError, RuntimeError) as exc:
        raise click.ClickException(str(exc)) from None
    except KeyboardInterrupt as exc:
        log.warning("interrupted")
        click.echo(
            "\njuggle run: interrupted. Finished tasks are cached; run the same command again to resume.", err=True
        )
        # leave at once: every finished task is stored (atomic writes); the workers were stopped, and
        # the pool's threads, blocked on their dead pipes, must not hold the exit up
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(getattr(exc, "exit_code", 130))
    wall = time.perf_counter() - t0
    text = pipe.format_summary(summary, wall, logfile)
    log.info("summary\n%s", text)
    click.echo(text)
    if summary["failed"] or summary.get("problems"):
        sys.exit(1)


@main.command()
@click.argument("study", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.argument("deriv", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_csv",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Where to write the table (default DERIV/validation.csv).",
)
def validate(study, deriv, out_csv):
    """Compare DERIV with STUDY/truth/; print and write validation.csv; exit 0 only when all pass."""
    from .validate import format_table, validate_derivatives

    try:
        table = validate_derivatives(study, deriv, out_csv=out_csv)
    except (FileNotFoundError, ValueError) as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(format_table(table))
    n_fail = int((~table["pass"]).sum())
    click.echo(
        f"\nvalidation: {len(table) - n_fail} of {len(table)} checks pass → "
        f"{'PASS' if n_fail == 0 else 'FAIL'} (written to {out_csv or Path(deriv) / 'validation.csv'})"
    )
    sys.exit(0 if n_fail == 0 else 1)


@main.command(name="bids")
@click.argument("study", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="The BIDS folder to write (outside STUDY).",
)
@click.option("--force", is_flag=True, help="Replace an existing, non-empty --out folder whole.")
def bids_cmd(study, out_dir, force):
    """Write STUDY as a raw BIDS dataset (motion + eye-tracking physio + events; docs/bids.md).

    STUDY is only read. `juggle run` reads the BIDS folder as it reads STUDY. A recording that
    does not load is listed and left out; the exit status is then 1.
    """
    from juggle_analysis.io import RecordingFormatError
    from juggle_analysis.io.bids import export_bids

    try:
        res = export_bids(study, out_dir, force=force)
    except RecordingFormatError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"juggle bids: {len(res.exported)} recording(s) written to {res.out}")
    for stem, err in res.skipped:
        click.echo(f"  skipped {stem}: {err}", err=True)
    sys.exit(1 if res.skipped else 0)


@main.command()
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder for the demo (default: ./juggle-demo). Holds study/ and derivatives/.",
)
@click.option("--subjects", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--sessions", type=click.IntRange(min=1), default=1, show_default=True)
@click.option(
    "--block-s",
    type=click.FloatRange(min=5),
    default=30.0,
    show_default=True,
    help="Length of each block half (s); the thesis used 120.",
)
@click.option("--seed", type=int, default=1, show_default=True)
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Analysis settings on top of the embedded defaults (pipelines/chapter8.toml).",
)
@click.option("--no-progress", is_flag=True)
def demo(out_dir, subjects, sessions, block_s, seed, jobs, config_file, no_progress):
    """Small synthetic study → run → report → validate, on the embedded defaults."""
    from .config import ConfigError
    from .demo import run_demo

    try:
        code = run_demo(
            out_dir or Path("juggle-demo"),
            subjects=subjects,
            sessions=sessions,
            block_s=block_s,
            seed=seed,
            jobs=jobs,
            progress=not no_progress,
            config_file=config_file,
        )
    except ConfigError as exc:
        raise click.ClickException(str(exc)) from None
    sys.exit(code)


def _subject_list(ctx, param, value):
    try:
        out = [int(x) for x in str(value).split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"expected comma-separated integers, got {value!r}") from None
    if not out or min(out) < 2:
        raise click.BadParameter("every study size must be at least 2 subjects")
    return out


@main.command()
@click.argument("design", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--replicates", "-k", type=click.IntRange(min=1), required=True, help="Simulated studies per size.")
@click.option(
    "--subjects", default="3,6,9", show_default=True, callback=_subject_list, help="Study sizes, comma-separated."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of replicate 0 (replicate r: seed + r).")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=1, show_default=True, help="Local worker processes.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Run the replicates on this Dask scheduler.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--keep", is_flag=True, help="Keep every replicate's study and derivatives under OUT/replicates/.")
@click.option("--no-progress", is_flag=True)
def power(design, replicates, subjects, seed, jobs, scheduler, out_dir, keep, no_progress):
    """Power of DESIGN (a `juggle synth --config` TOML) for the Chapter 8 findings.

    Simulates K studies per size, analyses each, writes OUT/power.csv, power.png and
    power.html (both levels: pooled cycles and subject means). See docs/power.md.
    With --scheduler the Dask workers need this package and OUT readable and
    writable at the same path.
    """
    from juggle.synthetic.config import load_config

    from .power import run_power

    if scheduler and jobs != 1:
        raise click.UsageError("--jobs and --scheduler are exclusive")
    try:
        cfg = load_config(design)
    except (ValueError, OSError) as exc:
        raise click.ClickException(f"{design}: {exc}") from None
    workdir = out_dir / "replicates" if (keep or scheduler) else None
    table = run_power(
        cfg,
        out_dir,
        replicates,
        subjects,
        seed=seed,
        jobs=jobs,
        scheduler=scheduler,
        keep=keep,
        progress=not no_progress,
        workdir=workdir,
    )
    click.echo(table.to_string(index=False))
    click.echo(f"written: {out_dir / 'power.csv'}, power.png, power.html")


if __name__ == "__main__":  # pragma: no cover
    main()
