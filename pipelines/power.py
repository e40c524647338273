"""``juggle power``: power of a design for the Chapter 8 findings, by simulation.

For each number of subjects and each replicate r (seed = ``seed + r``, the same
seeds at every size), a study of the design is simulated with the generator's
population (``juggle.synthetic.write_study``, without the ground-truth files
and the gaze calibration/validation recordings: the juggling and table
recordings are the same bytes), analysed by the pipeline without the steps
the findings do not use (:data:`SKIP_STAGES`), and the findings are decided
from the statistics tables they use (:data:`NEEDED_TABLES`, computed from the
study's cycle table as the stats step computes them;
``juggle_analysis.stats.power``).  Leaving these out does not change a
replicate's findings: the gaze calibration and validation recordings and steps feed only the
gaze columns of the cycle table (``gaze_error_lt5_frac``, ``pursuit_gain_mid``)
and the gaze tables, and no finding uses them (every statistics table is
computed per variable).  Replicates run in parallel
(a local process pool, or a Dask cluster); each is a pure function of
(design, subjects, seed), so ``power.csv`` does not depend on the executor.
Streaming: a replicate's study and derivatives are deleted once analysed,
unless ``keep`` (then they stay under ``OUT/replicates/``).

Outputs in OUT: ``power.csv`` (SPEC columns), ``replicates.csv`` (one row per
replicate x finding x level: seed, p, direction, detected, status),
``power.png`` (power against subjects per finding, both levels) and
``power.html``.  User documentation: docs/power.md.
"""

from __future__ import annotations

import base64
import copy
import html
import io
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from juggle_analysis.io.files import atomic_write_bytes
from juggle_analysis.stats.power import FINDINGS, LEVELS, detect_findings, power_table

ALPHA = 0.05
#: the pipeline stages a replicate does not need: nothing the findings use comes from them
#: (calibration, validation: the gaze columns and tables; examples, report: figures; stats: the
#: tables are computed here, only :data:`NEEDED_TABLES`)
SKIP_STAGES = ("calibration", "validation", "examples", "stats", "report")
#: the stats tables the findings are decided from
NEEDED_TABLES = (
    "homogeneity_of_slopes",
    "f_ratio",
    "rm_anova",
    "condition_means",
    "kruskal_wallis",
    "friedman",
    "energy_loop",
)


def replicate_design(design: dict, subjects: int) -> dict:
    """The generator configuration of one replicate: ``design`` with ``design.subjects`` set."""
    cfg = copy.deepcopy(design)
    cfg.setdefault("design", {})["subjects"] = int(subjects)
    return cfg


def needed_tables(deriv: Path, config) -> dict[str, pd.DataFrame]:
    """The :data:`NEEDED_TABLES` of an analysed study, as the stats step writes and ``juggle power`` reads them.

    Parameters
    ----------
    deriv : path
        The derivatives folder (its ``cycles.parquet``, written by the database step).
    config : juggle.pipelines.config.PipelineConfig
        The analysis configuration (its ``stats`` section).

    Returns
    -------
    dict
        Table name → DataFrame, parsed from the CSV bytes the stats step would write.
    """
    from juggle_analysis.stats import run_all_stats

    from .steps import stats as stats_step
    from .steps._common import csv, stats_config

    path = Path(deriv) / "cycles.parquet"
    if not path.is_file():
        raise RuntimeError("no recording was analysed successfully: nothing to run statistics on")
    cycles = pd.read_parquet(path)
    tables = run_all_stats(cycles, stats_config(config.subset(stats_step.CONFIG_KEYS)), tables=NEEDED_TABLES)
    return {name: _read_table(csv(tables[name])) for name in NEEDED_TABLES}


def _read_table(data: bytes) -> pd.DataFrame:
    return pd.read_csv(io.BytesIO(data), keep_default_na=False, na_values=[""])


def analyse_replicate(study: Path, deriv: Path, skip: bool = True) -> dict[str, pd.DataFrame]:
    """Analyse one simulated study; return the :data:`NEEDED_TABLES`.

    ``skip`` (the power runner's way) leaves :data:`SKIP_STAGES` out and computes only the
    needed tables; ``skip=False`` runs every step and reads DERIV/stats/ (the same tables).
    """
    from . import config as C
    from .pipeline import build_pipeline, run_pipeline, skip_stages

    config = C.load_config(None)
    pipe = build_pipeline(study, deriv, config)
    if not skip:
        run_pipeline(pipe, jobs=1, progress=False)
        return {name: _read_table((Path(deriv) / "stats" / f"{name}.csv").read_bytes()) for name in NEEDED_TABLES}
    skip_stages(pipe, SKIP_STAGES, per_recording_ok=True)
    run_pipeline(pipe, jobs=1, progress=False)
    return needed_tables(deriv, config)


def run_replicate(job: dict) -> dict:
    """Simulate and analyse one study; return its detections (a picklable dict).

    ``job``: design (generator config dict), subjects, replicate, seed, workdir, keep,
    alpha.  Never raises for a failed analysis: ``status`` says what failed and every
    finding counts as not detected.
    """
    from juggle.synthetic import write_study

    n, r, seed = int(job["subjects"]), int(job["replicate"]), int(job["seed"])
    work = Path(job["workdir"]) / f"subjects-{n}_replicate-{r:04d}"
    study, deriv = work / "study", work / "derivatives"
    status = "ok"
    try:
        write_study(study, replicate_design(job["design"], n), seed, jobs=1, truth=False, calibrations=False)
        det = detect_findings(analyse_replicate(study, deriv), float(job["alpha"]))
    except Exception as exc:  # noqa: BLE001 - a failed replicate is data (not detected)
        status = f"failed: {type(exc).__name__}: {exc}"
        det = pd.DataFrame(
            [(f, lv, float("nan"), False, False) for f in FINDINGS for lv in LEVELS],
            columns=["finding", "level", "p", "direction_ok", "detected"],
        )
    finally:
        if not job["keep"]:
            shutil.rmtree(work, ignore_errors=True)
    det.insert(2, "subjects", n)
    det.insert(3, "replicate", r)
    det.insert(4, "seed", seed)
    det["status"] = status
    return {"subjects": n, "replicate": r, "rows": det.to_dict("records")}


def _jobs(design, subjects, replicates, seed, workdir, keep, alpha) -> list[dict]:
    return [
        {
            "design": design,
            "subjects": int(n),
            "replicate": r,
            "seed": int(seed) + r,
            "workdir": str(workdir),
            "keep": bool(keep),
            "alpha": alpha,
        }
        for n in subjects
        for r in range(int(replicates))
    ]


def _map_local(jobs: list[dict], n_jobs: int) -> Iterable[dict]:
    if n_jobs <= 1:
        for j in jobs:
            yield run_replicate(j)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=n_jobs, mp_context=mp.get_context("forkserver")) as ex:
        futs = [ex.submit(run_replicate, j) for j in jobs]
        for f in as_completed(futs):
            yield f.result()


def _map_dask(jobs: list[dict], scheduler) -> Iterable[dict]:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler, timeout="20s")
    try:
        futs = [client.submit(run_replicate, j, pure=False) for j in jobs]
        for f in as_completed(futs):
            yield f.result()
            f.release()
    finally:
        if client is not scheduler:
            client.close()


def figure(power: pd.DataFrame):
    """Power against subjects per finding (one panel per level), Wilson 95 % bars."""
    import numpy as np
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), constrained_layout=True)
    axes = fig.subplots(1, len(LEVELS), sharey=True)
    for ax, lv in zip(axes, LEVELS, strict=True):
        d = power[power["level"] == lv]
        for j, f in enumerate(FINDINGS):
            g = d[d["finding"] == f].sort_values("subjects")
            x = g["subjects"].to_numpy(float) + (j - 2.5) * 0.06
            y = g["power"].to_numpy(float)
            err = np.vstack([y - g["ci_low"].to_numpy(float), g["ci_high"].to_numpy(float) - y])
            ax.errorbar(x, y, yerr=err, marker="o", ms=4, capsize=2, lw=1, label=f)
        ax.axhline(0.8, color="gray", ls=":", lw=1)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("subjects")
        ax.set_title(lv)
        ax.set_xticks(sorted(set(d["subjects"])))
    axes[0].set_ylabel("power (fraction of replicates detecting)")
    axes[-1].legend(fontsize=7, frameon=False, loc="lower right")
    return fig


def _html(power: pd.DataFrame, png: bytes, meta: dict) -> str:
    rows = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in r) + "</tr>"
        for r in power.assign(
            power=power["power"].round(3), ci_low=power["ci_low"].round(3), ci_high=power["ci_high"].round(3)
        ).itertuples(index=False)
    )
    head = "".join(f"<th>{html.escape(c)}</th>" for c in power.columns)
    b64 = base64.b64encode(png).decode("ascii")
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>Power analysis</title>'
        "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style></head><body>"
        "<h1>Power analysis of the design</h1>"
        f"<p>{html.escape(meta['text'])}</p>"
        "<p>Power = share of simulated studies in which the finding is detected (p &lt; alpha and the thesis's "
        "direction), with Wilson 95 % intervals. <b>pooled_cycles</b>: tests on the pooled cycles, as the thesis "
        "ran them (cycles are not independent: pooled tests detect nearly everything); <b>subject_means</b>: "
        "tests on per-subject means. Definitions: docs/power.md.</p>"
        f'<img alt="power against subjects" src="data:image/png;base64,{b64}" style="max-width:100%">'
        f"<table><tr>{head}</tr>{rows}</table></body></html>\n"
    )


def run_power(
    design: dict,
    out: str | Path,
    replicates: int,
    subjects: Iterable[int] = (3, 6, 9),
    seed: int = 0,
    jobs: int = 1,
    scheduler=None,
    keep: bool = False,
    progress: bool = True,
    alpha: float = ALPHA,
    workdir: str | Path | None = None,
) -> pd.DataFrame:
    """Run the power analysis; write OUT/power.csv, replicates.csv, power.png, power.html; return power.

    Parameters
    ----------
    design : dict
        Generator configuration (``juggle synth --config`` tables; ``design.subjects``
        is replaced by each size).
    out : path
        Output folder.
    replicates : int
        Studies per size (K).
    subjects : iterable of int
        Study sizes.
    seed : int
        Seed of replicate 0 (replicate r uses ``seed + r`` at every size).
    jobs : int
        Local worker processes (ignored with ``scheduler``).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (or a Client) to run the replicates on.  The workers
        need this package and ``workdir`` (shared file system).
    keep : bool
        Keep each replicate's study and derivatives under OUT/replicates/.
    progress : bool
        tqdm progress bar of the replicates.
    alpha : float
        Significance level.
    workdir : path, optional
        Where replicates are simulated (default: a temporary folder, or OUT/replicates with ``keep``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    subjects = sorted({int(n) for n in subjects})
    if replicates < 1 or not subjects or min(subjects) < 2:
        raise ValueError("power: need replicates >= 1 and subject counts >= 2")
    tmp = None
    if workdir is None:
        if keep:
            workdir = out / "replicates"
        else:
            tmp = tempfile.TemporaryDirectory(prefix="juggle-power-")
            workdir = tmp.name
    Path(workdir).mkdir(parents=True, exist_ok=True)
    jobs_list = _jobs(design, subjects, replicates, seed, Path(workdir).resolve(), keep, alpha)
    stream = _map_dask(jobs_list, scheduler) if scheduler is not None else _map_local(jobs_list, int(jobs or 1))
    results = []
    try:
        from tqdm import tqdm

        with tqdm(total=len(jobs_list), desc="replicates", unit="study", disable=not progress) as bar:
            for res in stream:
                results.append(res)
                bar.update(1)
    finally:
        if tmp is not None:
            tmp.cleanup()
    results.sort(key=lambda r: (r["subjects"], r["replicate"]))
    per = pd.DataFrame([row for r in results for row in r["rows"]])
    power = power_table(per, alpha)
    atomic_write_bytes(out / "power.csv", power.to_csv(index=False, lineterminator="\n").encode())
    atomic_write_bytes(out / "replicates.csv", per.to_csv(index=False, lineterminator="\n").encode())
    buf = io.BytesIO()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = figure(power)
    FigureCanvasAgg(fig)
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    png = buf.getvalue()
    atomic_write_bytes(out / "power.png", png)
    d = design.get("design", {})
    text = (
        f"{replicates} simulated studies per size, subjects {subjects}, seeds {seed}…{seed + replicates - 1}; "
        f"design: {d.get('sessions', 'default')} session(s), blocks {d.get('blocks_ms', 'default')} ms, "
        f"{d.get('block_s', 'default')} s per half-block; alpha = {alpha}."
    )
    atomic_write_bytes(out / "power.html", _html(power, png, {"text": text}).encode())
    return power
