"""The thesis's tables (8.1, 8.2, 8.3, C.1, C.2) laid out with its rows and columns, and Markdown.

All tables are numeric DataFrames (MultiIndex rows/columns where the thesis
has grouped headers); :func:`to_markdown` renders them without extra
dependencies.  Tables 8.1-8.3 lay out what :func:`run_all_stats` computed
(they compute nothing themselves, so a table always agrees with
``stats/*.csv``): 8.1 and 8.3 are the pooled-cycle condition means ("averaged
across all subjects", as the thesis) and the F-ratios, 8.2 counts the subjects
of each mode of the ``modes`` table.  Tables C.1 and C.2 summarise
calibration.csv and gaze_validation.csv.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from .modes import MODES

VFB = {"with": "with", "without": "w.out"}


def _tempo_label(t: Any) -> str:
    return f"{int(t)}ms"


def _pooled_rows(df: pd.DataFrame | None, name: str) -> pd.DataFrame:
    if df is None:
        raise ValueError(f"the statistics lack the {name!r} table")
    if "level" in df.columns:
        df = df[df["level"].astype(str) == "pooled_cycles"]
    return df


def _stat(stats: Mapping[str, pd.DataFrame], name: str) -> pd.DataFrame:
    return _pooled_rows(stats.get(name), name)


def table_8_1(stats: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Table 8.1: mean flight time Δt [ms] and |θ| at impact [deg] per tempo x vision (pooled cycles).

    Parameters
    ----------
    stats : mapping of str to DataFrame
        The tables of :func:`run_all_stats` (``condition_means`` is read: its
        ``pooled_cycles`` rows of ``flight_time_s`` [s] and ``theta_impact_deg`` [deg],
        the cycle table's \\|θ\\|).

    Returns
    -------
    DataFrame
        Rows ``"Δt [ms]"``, ``"θ_impact [deg]"``; columns (tempo "400ms"..., vFB "with"/"w.out").
    """
    cm = _stat(stats, "condition_means")
    cells = {}
    for r in cm.itertuples(index=False):
        if r.variable in ("flight_time_s", "theta_impact_deg"):
            cells.setdefault((int(r.tempo_ms), str(r.vision)), {})[r.variable] = float(r.mean)
    levels = {"with": 0, "without": 1}
    cols, vals = [], {"Δt [ms]": [], "θ_impact [deg]": []}
    for tempo, vis in sorted(cells, key=lambda k: (k[0], levels.get(k[1], 2), k[1])):
        c = cells[(tempo, vis)]
        cols.append((_tempo_label(tempo), VFB.get(vis, vis)))
        vals["Δt [ms]"].append(c.get("flight_time_s", np.nan) * 1000.0)
        vals["θ_impact [deg]"].append(c.get("theta_impact_deg", np.nan))
    out = pd.DataFrame(vals, index=pd.MultiIndex.from_tuples(cols, names=["tempo Δt*", "vFB"])).T
    out.index.name = ""
    return out


def table_8_2(stats: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Table 8.2: number of subjects per behaviour mode (rows) x tempo (columns), with vision.

    Parameters
    ----------
    stats : mapping of str to DataFrame
        The tables of :func:`run_all_stats` (``modes`` is read: one row per subject x
        tempo with its ``mode``, classified by :func:`modes.classify` with the run's
        thresholds).
    """
    m = stats.get("modes")
    if m is None:
        raise ValueError("the statistics lack the 'modes' table")
    tempi = sorted({int(t) for t in m["tempo_ms"]}) if len(m) else []
    out = pd.DataFrame(0, index=list(MODES), columns=[_tempo_label(x) for x in tempi], dtype=int)
    for r in m.itertuples(index=False):
        if r.mode not in MODES:
            raise ValueError(f"modes table: unknown mode {r.mode!r}; expected one of {list(MODES)}")
        out.loc[r.mode, _tempo_label(r.tempo_ms)] += 1
    out.index.name = "mode"
    out.columns.name = "tempo Δt*"
    return out


def table_8_3(stats: Mapping[str, pd.DataFrame], vision_levels: tuple[str, str] = ("with", "without")) -> pd.DataFrame:
    """Table 8.3: energy at mid-flight [m²/s²] mean and SD per tempo x vision, and the F-ratio
    (variance without / with vision) with its two-sided p, on the pooled cycles.

    Parameters
    ----------
    stats : mapping of str to DataFrame
        The tables of :func:`run_all_stats` (``condition_means`` rows of
        ``energy_midflight_m2s2`` and the ``f_ratio`` rows, ``pooled_cycles`` level).
    vision_levels : (str, str)
        The with- and without-vision labels of the cycle table.

    Returns
    -------
    DataFrame
        Rows ``"with vFB"``, ``"without vFB"``; columns (tempo, ["mean", "SD", "F-r.", "p"]);
        F-r. and p are on the "with vFB" row (the thesis prints them once per tempo).
    """
    cm = _stat(stats, "condition_means")
    fr = _stat(stats, "f_ratio")
    energy = fr["variable"].iloc[0] if len(fr) else "energy_midflight_m2s2"
    cm = cm[cm["variable"] == energy]
    fr = fr.set_index(fr["tempo_ms"].astype(int))
    lw, lwo = vision_levels
    rows = {f"{lw} vFB": {}, f"{lwo} vFB": {}}
    for tempo in sorted({int(t) for t in cm["tempo_ms"]}):
        tl = _tempo_label(tempo)
        for vis in (lw, lwo):
            c = cm[(cm["tempo_ms"].astype(int) == tempo) & (cm["vision"].astype(str) == vis)]
            rows[f"{vis} vFB"][(tl, "mean")] = float(c["mean"].iloc[0]) if len(c) else np.nan
            rows[f"{vis} vFB"][(tl, "SD")] = float(c["sd"].iloc[0]) if len(c) else np.nan
            show = vis == lw and tempo in fr.index
            rows[f"{vis} vFB"][(tl, "F-r.")] = float(fr.loc[tempo, "statistic"]) if show else np.nan
            rows[f"{vis} vFB"][(tl, "p")] = float(fr.loc[tempo, "p"]) if show else np.nan
    out = pd.DataFrame(rows).T
    out.columns = pd.MultiIndex.from_tuples(out.columns, names=["tempo Δt*", ""])
    return out


def _subject_label(s: Any) -> str:
    s = str(s)
    return f"S{int(s)}" if s.isdigit() else s


_ORD = ["first", "second", "third", "fourth", "fifth", "sixth"]


def table_c_1(calibration: pd.DataFrame, by_session: bool = False) -> pd.DataFrame:
    """Table C.1: mean and SD of the calibration residuals [deg] per subject, θ and ϕ, by
    calibration (first, second, ... within the session, ordered by run) x eye.

    Input: calibration.csv (SPEC §6).  With ``by_session=False`` the sessions are
    pooled: the mean of the means and the root-mean-square of the SDs.
    """
    need = {
        "subject",
        "session",
        "run",
        "eye",
        "theta_res_mean_deg",
        "theta_res_sd_deg",
        "phi_res_mean_deg",
        "phi_res_sd_deg",
    }
    missing = sorted(need - set(calibration.columns))
    if missing:
        raise ValueError(f"calibration table lacks column(s) {missing} (docs/outputs.md, calibration.csv)")
    c = calibration.copy()
    c["subject"] = c["subject"].astype(str)
    c["session"] = c["session"].astype(str)
    c["k"] = c.groupby(["subject", "session"])["run"].rank(method="dense").astype(int)
    c["calib"] = [f"{_ORD[k - 1] if k <= len(_ORD) else str(k) + 'th'} calibration" for k in c["k"]]
    c["eye_label"] = c["eye"].astype(str).str.capitalize() + " eye [deg]"
    keys = ["subject", "session"] if by_session else ["subject"]
    recs = []
    for key, g in c.groupby(keys + ["k", "calib", "eye_label"], sort=True):
        key = key if isinstance(key, tuple) else (key,)
        base = tuple(_subject_label(key[0]) if i == 0 else key[i] for i in range(len(keys)))
        calib, eye = key[-2], key[-1]
        for ang, lab in (("theta", "θ"), ("phi", "ϕ")):
            recs.append(
                {
                    "row": base + (lab,),
                    "col_m": (key[len(keys)], calib, eye, "mean"),
                    "m": float(g[f"{ang}_res_mean_deg"].mean()),
                    "sd": float(np.sqrt(np.mean(np.square(g[f"{ang}_res_sd_deg"])))),
                }
            )
    data: dict = {}
    for r in recs:
        k, calib, eye, _ = r["col_m"]
        data.setdefault((k, calib, eye, "mean"), {})[r["row"]] = r["m"]
        data.setdefault((k, calib, eye, "SD"), {})[r["row"]] = r["sd"]
    out = pd.DataFrame(data)
    out = out[sorted(out.columns, key=lambda x: (x[0], x[2], x[3] != "mean"))]
    out.columns = pd.MultiIndex.from_tuples([c_[1:] for c_ in out.columns], names=["calibration", "eye", ""])
    subj_order = sorted(c["subject"].unique(), key=lambda s: (len(s), s))
    lab_order = {_subject_label(s): i for i, s in enumerate(subj_order)}
    out = out.loc[
        sorted(out.index, key=lambda r: (lab_order[r[0]],) + tuple(str(x) for x in r[1:-1]) + (r[-1] != "θ",))
    ]
    out.index = pd.MultiIndex.from_tuples(out.index, names=keys[:1] + keys[1:] + ["angle"])
    return out


def _pooled(means: np.ndarray, sds: np.ndarray, ns: np.ndarray) -> tuple[float, float]:
    """Mean and SD of the union of groups given their means, SDs and sizes (exact)."""
    ok = np.isfinite(means) & np.isfinite(ns) & (ns > 0)
    m, s, n = means[ok], np.nan_to_num(sds[ok]), ns[ok]
    N = n.sum()
    if N == 0:
        return np.nan, np.nan
    mu = float((n * m).sum() / N)
    if N < 2:
        return mu, np.nan
    ss = ((n - 1) * s**2).sum() + (n * (m - mu) ** 2).sum()
    return mu, float(np.sqrt(ss / (N - 1)))


def validation_long(wide: pd.DataFrame) -> pd.DataFrame:
    """gaze_validation.csv as written by the pipeline (one row per recording, ``gaze.validate_gaze``:
    ``left_dtheta_mean_deg`` …, ``head_theta_min_deg`` …) → one row per recording × eye with the
    columns :func:`table_c_2` reads (``eye``, ``dtheta_mean_deg`` …, ``n``, ``theta_h_min_deg`` …)."""
    keys = [c for c in ("subject", "session", "run", "position", "pattern", "check") if c in wide.columns]
    rows = []
    for eye in ("left", "right"):
        part = wide[keys].copy()
        part["eye"] = eye
        for q in ("dtheta", "dphi", "dalpha"):
            part[f"{q}_mean_deg"] = wide[f"{eye}_{q}_mean_deg"].to_numpy()
            part[f"{q}_sd_deg"] = wide[f"{eye}_{q}_sd_deg"].to_numpy()
        part["n"] = wide[f"{eye}_dalpha_n"].to_numpy()
        for a in ("theta", "phi", "psi"):
            for b in ("min", "max"):
                if f"head_{a}_{b}_deg" in wide.columns:
                    part[f"{a}_h_{b}_deg"] = wide[f"head_{a}_{b}_deg"].to_numpy()
        rows.append(part)
    return pd.concat(rows, ignore_index=True)


def table_c_2(validation: pd.DataFrame) -> pd.DataFrame:
    """Table C.2: gaze errors [deg] per standing position x head pattern, averaged across subjects.

    Input: gaze_validation.csv rows (subject, session, position, pattern, eye,
    dtheta_/dphi_/dalpha_ mean and SD, n).  Means are n-weighted and SDs are the
    SD of the pooled samples (exact from the group means, SDs and n).  Optional
    head-angle range columns ``theta_h_min_deg``/``theta_h_max_deg`` (and phi_h,
    psi_h) are shown as min/max when present.
    Rows (position, "P<k>"), plus ("A", "P1 (end)") for rows whose ``check`` is
    "end" (the end-of-session calibration evaluated with the beginning one, as in
    the thesis); columns (quantity, "mean"/"SD"), e.g. ("Δθ_left", "mean").  The
    pipeline's wide per-recording rows are accepted too (:func:`validation_long`).
    """
    if "left_dtheta_mean_deg" in validation.columns and "eye" not in validation.columns:
        validation = validation_long(validation)
    need = {
        "position",
        "pattern",
        "eye",
        "dtheta_mean_deg",
        "dtheta_sd_deg",
        "dphi_mean_deg",
        "dphi_sd_deg",
        "dalpha_mean_deg",
        "dalpha_sd_deg",
        "n",
    }
    missing = sorted(need - set(validation.columns))
    if missing:
        raise ValueError(f"validation table lacks column(s) {missing} (docs/outputs.md, gaze_validation.csv)")
    v = validation.copy()
    end = v["check"].astype(str).eq("end") if "check" in v.columns else pd.Series(False, index=v.index)
    v["pattern_label"] = ["P" + str(int(p)) + (" (end)" if e else "") for p, e in zip(v["pattern"], end, strict=True)]
    data: dict = {}
    for (pos, pat), g in v.groupby(["position", "pattern_label"], sort=True):
        key = (str(pos), pat)
        for h in ("theta_h", "phi_h", "psi_h"):
            sym = {"theta_h": "θ_h", "phi_h": "ϕ_h", "psi_h": "ψ_h"}[h]
            if f"{h}_min_deg" in g.columns and f"{h}_max_deg" in g.columns:
                data.setdefault((sym, "min"), {})[key] = float(g[f"{h}_min_deg"].min())
                data.setdefault((sym, "max"), {})[key] = float(g[f"{h}_max_deg"].max())
        for eye in ("left", "right"):
            ge = g[g["eye"].astype(str) == eye]
            for q, sym in (("dtheta", "Δθ"), ("dphi", "Δϕ"), ("dalpha", "Δ|α|")):
                if ge.empty:
                    m = s = np.nan
                else:
                    m, s = _pooled(
                        ge[f"{q}_mean_deg"].to_numpy(float), ge[f"{q}_sd_deg"].to_numpy(float), ge["n"].to_numpy(float)
                    )
                data.setdefault((f"{sym}_{eye}", "mean"), {})[key] = m
                data.setdefault((f"{sym}_{eye}", "SD"), {})[key] = s
    out = pd.DataFrame(data)
    out = out.loc[sorted(out.index, key=lambda k: ("(end)" in k[1], k))]  # the thesis's end row comes last
    out.columns = pd.MultiIndex.from_tuples(out.columns, names=["", ""])
    out.index = pd.MultiIndex.from_tuples(out.index, names=["position", "pattern"])
    return out


# ----------------------------------------------------------------------------- Markdown


def _fmt(x: Any, digits: int) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return ""
        if float(x).is_integer() and abs(x) < 1e15:
            return str(int(x))
        s = f"{x:.{digits}f}".rstrip("0").rstrip(".")
        return "0" if s in ("-0", "") else s
    return str(x).replace("|", "\\|")


def _is_p_column(c) -> bool:
    return (c[-1] if isinstance(c, tuple) else c) == "p"


def _fmt_p(p) -> str:
    """A p-value cell: "< 0.001" below 0.001 (never a rounded 0), else three decimals."""
    if p is None or not np.isfinite(p):
        return ""
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def to_markdown(df: pd.DataFrame, digits: int = 2, index: bool = True) -> str:
    """GitHub-flavoured Markdown table of ``df`` (no tabulate dependency).

    MultiIndex columns are joined with a space ("400ms with"); MultiIndex rows
    become one column per level with repeated labels blanked (as the thesis
    prints grouped rows).  Floats are rounded to ``digits`` decimals, trailing
    zeros dropped; NaN prints empty. Columns named ``p`` print "< 0.001" or three
    decimals, never a p rounded to 0.
    """

    def colname(c):
        if isinstance(c, tuple):
            return " ".join(str(x) for x in c if str(x) != "").strip()
        return str(c)

    headers, body = [], []
    if index:
        names = list(df.index.names) if isinstance(df.index, pd.MultiIndex) else [df.index.name]
        headers += [str(n) if n is not None else "" for n in names]
    headers += [colname(c).replace("|", "\\|") for c in df.columns]
    prev: tuple = ()
    for idx, (_, r) in zip(df.index, df.iterrows(), strict=True):
        cells = []
        if index:
            lab = idx if isinstance(idx, tuple) else (idx,)
            shown = []
            same = True
            for i, x in enumerate(lab):
                same = same and i < len(prev) and prev[i] == x and i < len(lab) - 1
                shown.append("" if same else _fmt(x, digits))
            prev = lab
            cells += shown
        cells += [
            _fmt_p(x) if _is_p_column(c) else _fmt(x, digits) for c, x in zip(df.columns, r.tolist(), strict=True)
        ]
        body.append(cells)
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(c) + " |" for c in body]
    return "\n".join(lines) + "\n"
