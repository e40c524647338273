"""Sessions: what serves each recording of a session (table frame, gaze calibrations, anthropometry).

A session's recordings share the lab→table transform (from its table
recording), the apparatus and marker roles (study.json), the subject's
anthropometry and the gaze calibrations fitted on its calibration recordings.
This module owns those choices, so that a notebook and ``juggle run`` give the
same rows:

* **session clock**: seconds since the session's first sidecar ``start_time``
  (:func:`session_start`, :func:`session_time_s`); a juggling block's time is
  its start + half the design's ``block_s``, a calibration's its mid-time;
* **calibration or validation** (:func:`recording_purpose`): the sidecar's
  ``purpose``, else the A/P1 calibration recording is a calibration and the
  other patterns are validations (thesis C.2.3);
* **anthropometry** (:func:`subject_anthropometry`): study.json's
  ``anthropometry`` (thesis C.18/C.19 constants, defaulting to
  :data:`~juggle_analysis.io.sidecar.DEFAULT_ANTHROPOMETRY`) with the
  per-subject overrides of ``gaze.eye_centres``;
* **which calibration serves a block** (:func:`block_context`): the one of
  ``gaze.calibration_assignment`` at the block's time; no successful
  calibration → no gaze (NaN columns), never made-up gains.

Examples
--------
>>> import juggle_analysis as ja                                # doctest: +SKIP
>>> study = ja.scan_study("STUDY")                               # doctest: +SKIP
>>> session = ja.load_session(study, subject="01", session="1")  # doctest: +SKIP
>>> rec = study.find(subject="01", session="1", task="juggle")[0]  # doctest: +SKIP
>>> impacts, cycles = ja.analyze_recording(rec, session)        # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from datetime import datetime

import numpy as np
import pandas as pd

from .config import AnalysisConfig
from .io import RecordingFormatError
from .recording import SessionContext, prepare_recording, pupils_on_markers, recording_gaze
from .recording import analyze_recording as _analyze_with_context

__all__ = [
    "CalibrationFit",
    "Session",
    "analyze_recording",
    "block_context",
    "calibration_recordings",
    "fit_recording_calibration",
    "head_angles",
    "load_session",
    "recording_purpose",
    "session_start",
    "session_time_s",
    "subject_anthropometry",
    "validate_fit",
    "validate_recording",
    "without_samples",
]


# ----------------------------------------------------------------------------- clock and classification


def _start(rec) -> datetime | None:
    """The recording's start time in UTC (an offset-free time is taken as UTC)."""
    from .io.sidecar import start_time_utc

    try:
        return start_time_utc(rec.sidecar)
    except (TypeError, KeyError, ValueError):
        return None


def session_start(recordings) -> datetime | None:
    """The session clock's origin: the earliest sidecar ``start_time`` of the readable recordings.

    Parameters
    ----------
    recordings : list of juggle_analysis.io.Recording
        The session's recordings (``Study.find(subject=..., session=...)``).

    Returns
    -------
    datetime or None
        None when no readable recording has a ``start_time``.
    """
    starts = [t for t in (_start(r) for r in recordings if r.ok) if t is not None]
    return min(starts) if starts else None


def session_time_s(rec, start: datetime | None) -> float:
    """A recording's start on the session clock.

    Parameters
    ----------
    rec : juggle_analysis.io.Recording
    start : datetime or None
        The clock's origin (:func:`session_start`).

    Returns
    -------
    float
        Seconds from ``start`` to the recording's ``start_time``; 0 when either is unknown.
    """
    t = _start(rec)
    return 0.0 if (t is None or start is None) else (t - start).total_seconds()


def recording_purpose(rec) -> str:
    """``"calibration"`` or ``"validation"`` for a ``task-calib`` recording.

    The sidecar's ``purpose`` when given; otherwise the A/P1 recording (thesis
    C.2.3: head at rest, first pattern) calibrates and the other patterns validate.

    Examples
    --------
    >>> from types import SimpleNamespace as R
    >>> recording_purpose(R(sidecar={}, acq="A", pattern=1)), recording_purpose(R(sidecar={}, acq="B", pattern=2))
    ('calibration', 'validation')
    """
    p = (rec.sidecar or {}).get("purpose")
    if p in ("calibration", "validation"):
        return p
    return "calibration" if (rec.acq, rec.pattern) in (("A", 1), (None, None)) else "validation"


def subject_anthropometry(study_anthropometry: dict | None, subject: str, eye_centres: dict | None = None):
    """The subject's eye-centre model: study.json's constants with the subject's overrides.

    Parameters
    ----------
    study_anthropometry : dict or None
        study.json ``anthropometry`` (``eye_back_m``, ``eye_lateral_m``, m; thesis C.18, C.19).
    subject : str
        Subject label (``"01"``).
    eye_centres : dict, optional
        ``gaze.eye_centres``: per subject either the constants
        (``{"eye_back_m": 0.095}``) or explicit centres (``{"left": [x, y, z],
        "right": [x, y, z]}``, m, corrected head frame).

    Returns
    -------
    anthropometry : dict
        The constants used for this subject.
    centres : dict or None
        ``{"left": (x, y, z), "right": (x, y, z)}`` when given explicitly.

    Examples
    --------
    >>> subject_anthropometry({"eye_back_m": 0.09, "eye_lateral_m": 0.01}, "01", {"01": {"eye_back_m": 0.1}})
    ({'eye_back_m': 0.1, 'eye_lateral_m': 0.01}, None)
    """
    anth = dict(study_anthropometry or {})
    ov = (eye_centres or {}).get(str(subject), {})
    for k in ("eye_back_m", "eye_lateral_m"):
        if k in ov:
            anth[k] = ov[k]
    centres = {"left": tuple(ov["left"]), "right": tuple(ov["right"])} if "left" in ov else None
    return anth, centres


# ----------------------------------------------------------------------------- calibration and validation


@dataclass
class CalibrationFit:
    """One fitted calibration recording.

    ``calibration``: the ``gaze.CalibrationResult`` (gains A, hold matrix M, per-sample fit);
    ``samples``: the Fig. C.4 data (``gaze.calibration_samples``); ``prepared``: the
    recording in the table frame; ``target``: the fixation target (m); ``context``:
    the session context with this calibration and the subject's anthropometry.
    """

    calibration: object
    samples: pd.DataFrame
    prepared: object
    target: np.ndarray
    context: SessionContext


def _prepare_calib(rec, context: SessionContext, config: AnalysisConfig):
    """A calib recording in the table frame, filtered; its head markers and fixation target."""
    markers, eye, _ = rec.load_all()
    if eye is None:
        raise RecordingFormatError(rec.paths.get("optotrak"), "calibration recording without eye data")
    prep = prepare_recording(markers, eye, rec.sidecar, context, config)
    tgt_label = rec.sidecar.get("target_marker", "target")
    if tgt_label not in prep.markers:
        raise RecordingFormatError(rec.paths.get("optotrak"), f"no target marker {tgt_label!r}")
    return prep, [prep.markers[h] for h in context.markers["head"]], prep.markers[tgt_label]


def fit_recording_calibration(
    rec, context: SessionContext, config: AnalysisConfig | None = None, session_time: float = 0.0
) -> CalibrationFit:
    """Fit the gaze calibration of one calibration recording (thesis C.14–C.17, C.B).

    Parameters
    ----------
    rec : juggle_analysis.io.Recording
        A ``task-calib`` calibration recording (markers, eye data, sidecar).
    context : SessionContext
        The session's context (table transform, apparatus, markers, study anthropometry).
    config : AnalysisConfig, optional
        ``filter`` and ``gaze`` sections (``gaze.fit_keywords()``, ``gaze.eye_centres``).
    session_time : float
        The recording's start on the session clock (s); the calibration's time is its mid-time.

    Returns
    -------
    CalibrationFit

    Raises
    ------
    RecordingFormatError
        No eye data, or no target marker.
    """
    from . import gaze as g

    cfg = config or AnalysisConfig()
    prep, (ta, tb, tc), target = _prepare_calib(rec, context, cfg)
    anth, centres = subject_anthropometry(context.anthropometry, rec.subject, cfg.gaze.eye_centres)
    pl, pr, vl, vr = pupils_on_markers(prep)
    cal = g.fit_calibration(
        ta,
        tb,
        tc,
        target,
        pl,
        pr,
        vl,
        vr,
        prep.rate_hz,
        context.apparatus.tilt_deg,
        float(rec.sidecar.get("primary_hold_s", 0.0)),
        anth,
        centres,
        time_s=session_time + 0.5 * prep.t.size / prep.rate_hz,
        **cfg.gaze.fit_keywords(),
    )
    samples = g.calibration_samples(cal, pl, pr)
    return CalibrationFit(cal, samples, prep, target, replace(context, calibration=cal, anthropometry=anth))


def without_samples(cal):
    """The calibration without its per-sample arrays.

    Parameters
    ----------
    cal : gaze.CalibrationResult

    Returns
    -------
    gaze.CalibrationResult
        Same gains A, hold matrix M, eye-centre settings and time (all that gaze needs); the
        per-sample ``used``/target/fitted arrays (the Fig. C.4 data) emptied.
    """
    eyes = {
        e: replace(c, used=np.zeros(0, bool), target_h=None, target_v=None, fitted_h=None, fitted_v=None)
        for e, c in cal.eyes.items()
    }
    return replace(cal, eyes=eyes)


def head_angles(gaze_df: pd.DataFrame, prep, pattern) -> pd.DataFrame:
    """Fig. C.5 data: the head angles of a calib recording over time.

    Parameters
    ----------
    gaze_df : pandas.DataFrame
        ``gaze.compute_gaze``'s per-sample table (``head_theta_deg``, ``head_phi_deg``, ``head_psi_deg``).
    prep : PreparedRecording
        The recording (its time base ``t``, s).
    pattern : int
        The calib pattern (thesis Fig. C.3).

    Returns
    -------
    pandas.DataFrame
        ``pattern, time_s, theta_h_deg, phi_h_deg, psi_h_deg`` (s, °).
    """
    return pd.DataFrame(
        {
            "pattern": int(pattern),
            "time_s": prep.t,
            "theta_h_deg": gaze_df["head_theta_deg"].to_numpy(),
            "phi_h_deg": gaze_df["head_phi_deg"].to_numpy(),
            "psi_h_deg": gaze_df["head_psi_deg"].to_numpy(),
        }
    )


def _validation_row(rec, prep, target, context: SessionContext, config: AnalysisConfig, check: str):
    from . import gaze as g

    gdf = recording_gaze(prep, context, config)
    row = g.validate_gaze(
        gdf,
        target,
        context.apparatus.tilt_deg,
        prep.rate_hz,
        subject=rec.subject,
        session=rec.session,
        run=rec.run,
        position=rec.sidecar["position"],
        pattern=rec.sidecar["pattern"],
        check=check,
    )
    return row, head_angles(gdf, prep, rec.sidecar["pattern"])


def validate_fit(rec, fit: CalibrationFit, config: AnalysisConfig | None = None, check: str = "validation"):
    """A calibration recording evaluated with its own calibration (Table C.2's A/P1 cell).

    Parameters
    ----------
    rec : juggle_analysis.io.Recording
        The recording ``fit`` was fitted on.
    fit : CalibrationFit
        From :func:`fit_recording_calibration`.
    config : AnalysisConfig, optional
    check : str
        The row's ``check`` label.

    Returns
    -------
    row, head_angles : pandas.DataFrame
        As :func:`validate_recording`.
    """
    return _validation_row(rec, fit.prepared, fit.target, fit.context, config or AnalysisConfig(), check)


def validate_recording(
    rec,
    context: SessionContext,
    calibrations: list,
    config: AnalysisConfig | None = None,
    session_time: float = 0.0,
    check: str = "validation",
):
    """Table C.2 row of a validation recording (thesis C.2.3) with the calibration nearest in time.

    Parameters
    ----------
    rec : juggle_analysis.io.Recording
        A ``task-calib`` recording (validation, or the end-of-session calibration for ``check="end"``).
    context : SessionContext
        The session's context (study anthropometry).
    calibrations : list of gaze.CalibrationResult
        The candidates (their ``time_s`` on the session clock); must not be empty.
    config : AnalysisConfig, optional
    session_time : float
        The recording's start on the session clock (s).
    check : str
        The row's ``check`` label (``"validation"`` or ``"end"``).

    Returns
    -------
    row : pandas.DataFrame
        ``gaze.validate_gaze``'s row.
    head_angles : pandas.DataFrame
        Fig. C.5 data (:func:`head_angles`).
    """
    from . import gaze as g

    if not calibrations:
        raise RuntimeError("no successful calibration in this session: the validation cannot be computed")
    cfg = config or AnalysisConfig()
    prep, _, target = _prepare_calib(rec, context, cfg)
    anth, _ = subject_anthropometry(context.anthropometry, rec.subject, cfg.gaze.eye_centres)
    t_mid = session_time + 0.5 * prep.t.size / prep.rate_hz
    cal = g.calibration_for_time(calibrations, t_mid, method="nearest")
    return _validation_row(rec, prep, target, replace(context, calibration=cal, anthropometry=anth), cfg, check)


def block_context(
    context: SessionContext, calibrations: list, subject: str, time_s: float, config: AnalysisConfig | None = None
) -> SessionContext:
    """The context that serves one juggling block: the calibration for its time and the subject's anthropometry.

    Parameters
    ----------
    context : SessionContext
        The session's context.
    calibrations : list of gaze.CalibrationResult
        The session's successful calibrations (may be empty: no gaze).
    subject : str
    time_s : float
        The block's time on the session clock (its start + half its length, s).
    config : AnalysisConfig, optional
        ``gaze.calibration_assignment`` ('nearest' or 'interpolate') and ``gaze.eye_centres``.

    Returns
    -------
    SessionContext
    """
    from . import gaze as g

    cfg = config or AnalysisConfig()
    anth, _ = subject_anthropometry(context.anthropometry, subject, cfg.gaze.eye_centres)
    cal = None
    if calibrations:
        cal = g.calibration_for_time(calibrations, time_s, method=cfg.gaze.calibration_assignment)
    return replace(context, calibration=cal, anthropometry=anth)


# ----------------------------------------------------------------------------- the session


@dataclass
class Session:
    """A session ready to analyse its juggling blocks (:func:`load_session`).

    Attributes
    ----------
    subject, session : str
    context : SessionContext
        Table transform, apparatus, marker roles, study anthropometry (no calibration).
    calibrations : list of gaze.CalibrationResult
        The successful calibrations, in session time order (``time_s`` on the session clock).
    fits : dict
        Calibration recording stem → :class:`CalibrationFit`.
    failed : dict
        Calibration recording stem → the error that stopped its fit.
    start : datetime or None
        The session clock's origin.
    block_s : float
        The design's block length (s).
    config : AnalysisConfig
    """

    subject: str
    session: str
    context: SessionContext
    calibrations: list = field(default_factory=list)
    fits: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)
    start: datetime | None = None
    block_s: float = 0.0
    config: AnalysisConfig = field(default_factory=AnalysisConfig)

    def block_time_s(self, rec) -> float:
        """A juggling block's time on the session clock: its start + half the block length (s)."""
        return session_time_s(rec, self.start) + 0.5 * self.block_s

    def context_for(self, rec) -> SessionContext:
        """The context that serves the juggling recording ``rec`` (:func:`block_context`)."""
        return block_context(self.context, self.calibrations, rec.subject, self.block_time_s(rec), self.config)


def calibration_recordings(recordings, start) -> list:
    """A session's calibration recordings, in session time order.

    Parameters
    ----------
    recordings : list of juggle_analysis.io.Recording
        The session's recordings.
    start : datetime or None
        The session clock's origin (:func:`session_start`).

    Returns
    -------
    list of juggle_analysis.io.Recording
        The ``task-calib`` recordings whose purpose is calibration (:func:`recording_purpose`), and
        the unreadable calib files (they are reported as failed calibrations), ordered by time then run.
    """
    return sorted(
        [r for r in recordings if r.task == "calib" and (not r.ok or recording_purpose(r) == "calibration")],
        key=lambda r: (session_time_s(r, start), r.run),
    )


def load_session(study, subject: str, session: str, config: AnalysisConfig | None = None) -> Session:
    """The table frame, gaze calibrations and anthropometry of one session of ``study``.

    Parameters
    ----------
    study : juggle_analysis.io.Study
        From :func:`juggle_analysis.io.scan_study`.
    subject, session : str
        Entity labels (``"01"``, ``"1"``).
    config : AnalysisConfig, optional
        Default: :func:`juggle_analysis.config.load_config`'s defaults.

    Returns
    -------
    Session
        A calibration recording that cannot be fitted is in ``Session.failed``;
        the session goes on with the others.

    Raises
    ------
    RecordingFormatError
        The session has no table recording, or more than one.
    """
    cfg = config or AnalysisConfig()
    recs = study.find(subject=subject, session=session)
    tables = [r for r in recs if r.task == "table"]
    if len(tables) != 1:
        raise RecordingFormatError(
            study.root / f"sub-{subject}" / f"ses-{session}",
            f"expected one table recording (task-table) in the session, found {len(tables)}",
        )
    context = SessionContext.from_table_recording(tables[0].load_markers(), study.meta)
    start = session_start(recs)
    out = Session(subject, session, context, start=start, block_s=float(study.meta["design"]["block_s"]), config=cfg)
    for r in calibration_recordings(recs, start):
        try:
            if not r.ok:
                raise r.errors[0]
            fit = fit_recording_calibration(r, context, cfg, session_time_s(r, start))
        except (RecordingFormatError, ValueError, KeyError) as exc:
            out.failed[r.stem] = f"{type(exc).__name__}: {exc}"
            continue
        out.fits[r.stem] = fit
        out.calibrations.append(fit.calibration)
    return out


def analyze_recording(rec, session, config: AnalysisConfig | None = None):
    """Impacts and cycles of one juggling recording, gaze included: exactly ``juggle run``'s rows.

    Parameters
    ----------
    rec : juggle_analysis.io.Recording
        A ``task-juggle`` recording.
    session : Session or SessionContext
        A :class:`Session` (its calibration for this block is chosen by
        :meth:`Session.context_for`) or a ready ``SessionContext``.
    config : AnalysisConfig, optional
        Default: the session's configuration.

    Returns
    -------
    impacts, cycles : pandas.DataFrame
        With ``subject``, ``session``, ``run`` columns first.

    Examples
    --------
    >>> impacts, cycles = analyze_recording(rec, load_session(study, "01", "1"))  # doctest: +SKIP
    """
    if isinstance(session, Session):
        cfg = config or session.config
        context = session.context_for(rec)
    else:
        cfg = config or AnalysisConfig()
        context = session
    impacts, cycles = _analyze_with_context(rec, context, cfg)
    keys = {"subject": rec.subject, "session": rec.session, "run": rec.run}
    return _with_keys(impacts, keys), _with_keys(cycles, keys)


def _with_keys(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    df = df.copy()
    for i, (k, v) in enumerate(keys.items()):
        if k not in df.columns:
            df.insert(i, k, v)
    return df
