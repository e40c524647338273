"""``juggle demo``: a small synthetic study → run → report → validate, on the embedded defaults.

The study is written by the synthetic generator's own ``synth`` command
(``OUT/study``, 3 subjects × 1 session with shortened blocks by default), the
pipeline runs it into ``OUT/derivatives`` with ``pipelines/chapter8.toml``,
the report stage writes ``report.html``, and ``juggle validate`` compares
everything with ``OUT/study/truth``. Re-running the demo reuses the study (if
it was written with the same settings) and the pipeline cache.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import click
import numpy as np
import pandas as pd


def write_demo_study(study: Path, subjects: int, sessions: int, block_s: float, seed: int) -> bool:
    """Write the synthetic study unless an identical one is already there. Returns True if written."""
    stamp = study.parent / "demo_study.json"
    params = {"subjects": subjects, "sessions": sessions, "block_s": block_s, "seed": seed}
    if (
        study.is_dir()
        and stamp.is_file()
        and json.loads(stamp.read_text()) == params
        and (study / "study.json").is_file()
    ):
        return False
    from juggle.synthetic.cli import synth

    if study.exists():
        shutil.rmtree(study)
    args = [
        str(study),
        "--subjects",
        str(subjects),
        "--sessions",
        str(sessions),
        "--block-s",
        str(block_s),
        "--seed",
        str(seed),
    ]
    try:
        synth.main(args=args, standalone_mode=False, prog_name="juggle synth")
    except click.exceptions.Exit as exc:
        if exc.exit_code:
            raise click.ClickException(f"juggle synth failed with exit status {exc.exit_code}") from None
    stamp.write_text(json.dumps(params))
    return True


def key_numbers(deriv: Path) -> list[str]:
    """A few headline figures of the derivatives (Table 8.1-style)."""
    lines = []
    rec = pd.read_csv(deriv / "recordings.csv", dtype={"subject": str, "session": str})
    lines.append(f"recordings: {int((rec['status'] == 'ok').sum())} ok, {int((rec['status'] != 'ok').sum())} failed")
    cpath = deriv / "cycles.parquet"
    if not cpath.is_file():
        return lines + ["no cycles.parquet (no recording was analysed)"]
    cyc = pd.read_parquet(cpath)
    sel = cyc[cyc["selected"].astype(bool)]
    lines.append(f"cycles: {len(cyc)} impacts, {len(sel)} selected steady-state cycles")
    if len(sel):
        g = sel.groupby(["tempo_ms", "vision"], observed=True).agg(
            flight_ms=("flight_time_s", lambda x: 1000 * float(np.nanmean(x))),
            theta_deg=("theta_impact_deg", "mean"),
            sync=("sync_index", "mean"),
            n=("flight_time_s", "size"),
        )
        lines.append("tempo × vision: mean flight time (ms), |θ| at impact (°), sync index, n")
        for (tempo, vision), r in g.iterrows():
            lines.append(
                f"  {tempo:6.0f} ms {vision:8s} {r['flight_ms']:7.1f} {r['theta_deg']:6.1f} "
                f"{r['sync']:6.2f} {int(r['n']):6d}"
            )
    return lines


def run_demo(
    out_dir: Path,
    subjects=3,
    sessions=1,
    block_s=30.0,
    seed=1,
    jobs=None,
    progress=True,
    echo=click.echo,
    config_file=None,
) -> int:
    """The whole demo; returns the exit status (0 = run without failures and validation passes)."""
    from .cli import _setup_logging
    from .config import load_config
    from .pipeline import build_pipeline, run_pipeline
    from .validate import format_table, validate_derivatives

    out_dir = Path(out_dir).resolve()
    study, deriv = out_dir / "study", out_dir / "derivatives"
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    echo(f"[1/4] synthetic study: {subjects} subject(s) × {sessions} session(s), blocks of {block_s:g} s → {study}")
    written = write_demo_study(study, subjects, sessions, block_s, seed)
    echo(f"      {'written' if written else 'reused (same settings)'} in {time.perf_counter() - t0:.1f} s")
    t1 = time.perf_counter()
    echo(f"[2/4] juggle run → {deriv}")
    cfg = load_config(config_file)
    logfile = _setup_logging(deriv, "juggle_run.log", verbose=False)
    pipe = build_pipeline(study, deriv, cfg)
    summary = run_pipeline(pipe, jobs=jobs, progress=progress)
    echo(pipe.format_summary(summary, time.perf_counter() - t1, logfile))
    echo("[3/4] report")
    report = deriv / "report.html"
    echo(f"      {report}" if report.is_file() else "      report.html was not written (see the failures above)")
    echo("[4/4] juggle validate")
    verdict_ok = False
    try:
        table = validate_derivatives(study, deriv)
        echo(format_table(table))
        verdict_ok = bool(table["pass"].all())
        echo(f"validation: {int(table['pass'].sum())} of {len(table)} checks pass → {'PASS' if verdict_ok else 'FAIL'}")
    except (FileNotFoundError, ValueError, KeyError) as exc:
        echo(f"validation could not run: {exc}")
    echo("")
    echo("key numbers:")
    try:
        for line in key_numbers(deriv):
            echo(f"  {line}")
    except (FileNotFoundError, KeyError) as exc:
        echo(f"  unavailable: {exc}")
    echo(f"report: {report if report.is_file() else '(not written)'}")
    echo(
        f"verdict: {'PASS' if verdict_ok and not summary['failed'] else 'FAIL'}  "
        f"(total {time.perf_counter() - t0:.1f} s)"
    )
    return 0 if verdict_ok and not summary["failed"] and not summary.get("problems") else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run_demo(Path("juggle-demo")))
