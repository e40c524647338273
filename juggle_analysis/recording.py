"""Per-recording analysis entry point (§8.2.2, SPEC §4.2–4.8).

``analyze_recording(recording, session_context, config) -> (impacts, cycles)``

* ``recording``: a ``juggle_analysis.io`` ``Recording`` (``.sidecar``,
  ``.load_markers()``, ``.load_eye()``), or any object with those members.
* ``session_context``: ``SessionContext`` — the session's lab→table transform,
  the apparatus (study.json ``apparatus``), marker roles (study.json
  ``markers``), and optionally the gaze calibration and anthropometry.
* ``config``: ``AnalysisConfig`` (``juggle_analysis.config``) — filter cut-offs,
  impact detection, activity thresholds, selection rules and gaze settings, the
  thesis's values by default.

Which calibration and anthropometry serve a recording of a session is
``juggle_analysis.session``'s choice (``load_session``, ``block_context``).

Stages: markers → table frame (SPEC §2) → filtering (head 48 Hz, arms 10 Hz,
puck unfiltered; eye pupils 48 Hz) → arm angles and their derivatives →
impacts (``juggle_analysis.impacts``) → cycle table (``cycles``) → gaze
metrics (``juggle_analysis.gaze`` when a calibration is given) → selection.

Choices not fixed by the thesis or SPEC (all configurable, defaults below):
* Butterworth order 4 per pass (forward–backward: order 8, cut-off at −6 dB);
  gaps ≤ 50 ms bridged (cubic Hermite), longer gaps split the filtering.
* Arm speed and acceleration at impact and the activity criterion use the arm
  angle low-passed at 15 Hz (``FilterConfig.arm_impact_cutoff_hz``,
  ``arm_activity_cutoff_hz``), active bursts < 40 ms ignored
  (``MetricsConfig.activity_min_burst_s``): the 10-Hz signals measurably bias
  them against noise-free truth (see ``FilterConfig``). Everything else on the
  arms (the arm angle at impact, the sync index, the squared velocity) uses 10 Hz.
* Eye samples are put on the Optotrak clock with the sidecar's ``eye_offset_s``;
  the eyes-closed fraction counts the eye samples in [t_{k−1}, t_k).
* The gaze stage runs only when ``SessionContext.calibration`` is set (which
  calibration serves which block is the caller's choice); otherwise the gaze
  columns are NaN. Pupils are filtered only when gaze is computed.
* Impact detection and selection thresholds: ``impacts.ImpactConfig`` and
  ``selection.SelectionConfig`` (flight time within 40 % of the tempo, arm speed
  at impact ≥ 50 % of the recording's median).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .config import AnalysisConfig, FilterConfig, MetricsConfig
from .cycles import CYCLE_COLUMNS, build_cycle_table
from .frames import Apparatus, TableTransform, arm_angle, polar, table_transform_from_markers
from .impacts import ArmKinematics, detect_impacts
from .io.sidecar import DEFAULT_ANTHROPOMETRY
from .metrics import activity_mask
from .selection import select_cycles
from .signals import butter_sos, central_difference, lowpass_zero_phase, second_difference

__all__ = [
    "FilterConfig",
    "MetricsConfig",
    "AnalysisConfig",
    "SessionContext",
    "PreparedRecording",
    "NoPuckError",
    "prepare_recording",
    "analyze_prepared",
    "analyze_recording",
    "recording_timeseries",
    "recording_gaze",
    "filtered_pupils",
    "pupils_on_markers",
    "LazyMarkers",
    "EyeSignals",
    "DEFAULT_MARKERS",
]

DEFAULT_MARKERS = {
    "head": ["head_a", "head_b", "head_c"],
    "arm_left_tip": "arm_left_tip",
    "arm_right_tip": "arm_right_tip",
    "puck": "puck",
    "target": "target",
    "table": ["table_pivot_left", "table_pivot_right", "table_top"],
}


class NoPuckError(ValueError):
    """The recording has no puck marker (or it is never visible): impacts cannot be detected."""


@dataclass
class SessionContext:
    """What a session provides to the analysis of each of its recordings.

    transform : lab → table ``TableTransform`` (from the session's table recording);
    apparatus : ``Apparatus`` (study.json ``apparatus``); markers : marker roles
    (study.json ``markers``); calibration : the session's gaze calibration for
    this recording (passed unchanged to ``juggle_analysis.gaze``) or None;
    anthropometry : study.json ``anthropometry`` (+ per-subject overrides).
    """

    transform: TableTransform
    apparatus: Apparatus = field(default_factory=Apparatus)
    markers: dict = field(default_factory=lambda: dict(DEFAULT_MARKERS))
    calibration: object | None = None
    anthropometry: dict | None = None

    @classmethod
    def from_table_recording(
        cls, table_markers, study_meta: dict | None = None, calibration=None, anthropometry: dict | None = None
    ) -> SessionContext:
        """Context from a session's table recording (``MarkerData``) and study.json (``Study.meta``)."""
        meta = study_meta or {}
        markers = {**DEFAULT_MARKERS, **(meta.get("markers") or {})}
        app = Apparatus.from_dict(meta.get("apparatus"))
        tr = table_transform_from_markers(table_markers, tuple(markers["table"]), pivot_x_m=app.pivot_x_m)
        return cls(
            transform=tr,
            apparatus=app,
            markers=markers,
            calibration=calibration,
            anthropometry=anthropometry or meta.get("anthropometry"),
        )


@dataclass
class PreparedRecording:
    """Table-frame, filtered signals of one recording on the Optotrak time base.

    ``markers``: label → (N, 3) table-frame positions (m), filtered per role (a ``LazyMarkers``
    mapping: computed on first access);
    ``puck_xy``: (N, 2) unfiltered puck or None; ``mu``/``dmu``/``ddmu``: arm
    angle (rad) and its central-difference derivatives, per side, or None;
    ``eye``: None or an ``EyeSignals`` mapping with ``t`` (Optotrak clock), ``left_xy_raw``,
    ``right_xy_raw`` (pixels, on the eye samples), ``valid_left``, ``valid_right``, and
    ``left_xy``, ``right_xy``: the pupils low-passed at ``filter.eye_cutoff_hz``, computed on
    first access (only the gaze stage needs them).
    """

    t: np.ndarray
    rate_hz: float
    markers: dict
    puck_xy: np.ndarray | None
    mu: dict | None
    dmu: dict | None
    ddmu: dict | None
    eye: dict | None
    sidecar: dict
    arm_kin: dict = field(default_factory=dict)  # cut-off → {side: (mu, dmu, ddmu)}


class LazyMarkers(Mapping):
    """label → (N, 3) table-frame positions (m), filtered at the label's cut-off; each marker is
    transformed and filtered on first access and cached (markers nobody uses cost nothing)."""

    def __init__(
        self, marker_data, transform: TableTransform, cutoffs: dict, rate_hz: float, order: int, max_gap_samples: int
    ):
        self._md, self._tr, self._cut = marker_data, transform, cutoffs
        self._rate, self._order, self._gap = rate_hz, order, max_gap_samples
        self._raw: dict = {}
        self._filt: dict = {}

    def table_frame(self, label: str) -> np.ndarray:
        """Unfiltered table-frame positions of one marker."""
        if label not in self._raw:
            self._raw[label] = self._tr.apply(self._md[label])
        return self._raw[label]

    def __getitem__(self, label: str) -> np.ndarray:
        if label not in self._filt:
            if label not in self._cut:
                raise KeyError(label)
            self._filt[label] = lowpass_zero_phase(
                self.table_frame(label), self._rate, self._cut[label], self._order, self._gap
            )
        return self._filt[label]

    def __contains__(self, label) -> bool:
        return label in self._cut

    def __iter__(self):
        return iter(self._md.labels)

    def __len__(self):
        return len(self._md.labels)


def _role_cutoffs(markers: dict, cfg: FilterConfig) -> dict:
    roles = {}
    for lab in markers.get("head", []):
        roles[lab] = cfg.head_cutoff_hz
    for key in ("arm_left_tip", "arm_right_tip"):
        if markers.get(key):
            roles[markers[key]] = cfg.arm_cutoff_hz
    if markers.get("puck"):
        roles[markers["puck"]] = cfg.puck_cutoff_hz
    return roles


def prepare_recording(
    marker_data, eye_data, sidecar: dict, context: SessionContext, config: AnalysisConfig | None = None
) -> PreparedRecording:
    """Frames and filtering (SPEC §4.2–4.3, 4.5) of one recording's arrays.

    marker_data : ``MarkerData`` (lab frame, m); eye_data : ``EyeData`` or None; sidecar : dict.
    """
    cfg = config or AnalysisConfig()
    fc = cfg.filter
    rate = float(marker_data.rate_hz)
    dt = 1.0 / rate
    t = marker_data.time_s
    max_gap = int(round(fc.max_gap_s * rate))
    roles = _role_cutoffs(context.markers, fc)
    cutoffs = {lab: roles.get(lab, fc.other_cutoff_hz) for lab in marker_data.labels}
    for cut in set(cutoffs.values()) | {fc.arm_impact_cutoff_hz, fc.arm_activity_cutoff_hz}:
        if cut is not None:
            butter_sos(fc.order, cut, rate)  # a bad cut-off fails here, not at first use
    markers = LazyMarkers(
        marker_data,
        context.transform,
        {lab: roles.get(lab, fc.other_cutoff_hz) for lab in marker_data.labels},
        rate,
        fc.order,
        max_gap,
    )
    m = context.markers
    puck = markers[m["puck"]] if m.get("puck") in marker_data.labels else None
    puck_xy = None if puck is None else puck[:, :2]
    mu = dmu = ddmu = None
    arm_kin = {}
    if m.get("arm_left_tip") in markers and m.get("arm_right_tip") in markers:
        app = context.apparatus
        for cut in dict.fromkeys([fc.arm_cutoff_hz, fc.arm_impact_cutoff_hz, fc.arm_activity_cutoff_hz]):
            if cut == fc.arm_cutoff_hz:
                tips = {s: markers[m[f"arm_{s}_tip"]] for s in ("left", "right")}
            else:
                tips = {
                    s: lowpass_zero_phase(markers.table_frame(m[f"arm_{s}_tip"])[:, :2], rate, cut, fc.order, max_gap)
                    for s in ("left", "right")
                }
            kin = {}
            for side, piv in (("left", app.pivot_left_xy), ("right", app.pivot_right_xy)):
                a = arm_angle(tips[side][:, :2], piv)
                kin[side] = (a, central_difference(a, dt), second_difference(a, dt))
            arm_kin[cut] = kin
        base = arm_kin[fc.arm_cutoff_hz]
        mu = {s: base[s][0] for s in base}
        dmu = {s: base[s][1] for s in base}
        ddmu = {s: base[s][2] for s in base}
    eye = None
    if eye_data is not None:
        off = float(sidecar.get("eye_offset_s", 0.0) or 0.0)
        te = eye_data.time_s - off
        eye = EyeSignals(
            {
                "t": te,
                "left_xy_raw": np.stack([eye_data.left.x, eye_data.left.y], -1),
                "right_xy_raw": np.stack([eye_data.right.x, eye_data.right.y], -1),
                "valid_left": eye_data.left.valid.copy(),
                "valid_right": eye_data.right.valid.copy(),
            },
            fc,
            rate,
        )
    return PreparedRecording(t, rate, markers, puck_xy, mu, dmu, ddmu, eye, dict(sidecar), arm_kin)


class EyeSignals(Mapping):
    """Eye-tracker signals of a prepared recording; ``left_xy`` / ``right_xy`` (pupils low-passed
    at the eye cut-off, zero-phase, NaN-aware) are computed on first access and cached."""

    def __init__(self, base: dict, filter_config: FilterConfig, fallback_rate_hz: float):
        self._d = dict(base)
        self._fc = filter_config
        self._rate = fallback_rate_hz

    def _filter(self):
        fc, te = self._fc, self._d["t"]
        erate = 1.0 / np.median(np.diff(te)) if te.size > 1 else self._rate
        egap = int(round(fc.max_gap_s * erate))
        both = lowpass_zero_phase(
            np.concatenate([self._d["left_xy_raw"], self._d["right_xy_raw"]], 1),
            erate,
            fc.eye_cutoff_hz,
            fc.order,
            egap,
        )
        self._d["left_xy"], self._d["right_xy"] = both[:, :2], both[:, 2:]

    def __getitem__(self, key):
        if key in ("left_xy", "right_xy") and key not in self._d:
            self._filter()
        return self._d[key]

    def __iter__(self):
        return iter(list(self._d) + [k for k in ("left_xy", "right_xy") if k not in self._d])

    def __len__(self):
        return len(list(iter(self)))


def filtered_pupils(prep: PreparedRecording):
    """Zero-phase low-passed pupil centres, left and right (n, 2) each (filtered with the eye cut-off
    ``prep`` was prepared with)."""
    return prep.eye["left_xy"], prep.eye["right_xy"]


def pupils_on_markers(prep: PreparedRecording):
    """Filtered pupil centres and their validity on the Optotrak samples (eye clock − offset).

    Parameters
    ----------
    prep : PreparedRecording
        With eye data (``prep.eye`` not None); the pupils are filtered with the eye cut-off
        ``prep`` was prepared with.

    Returns
    -------
    pupil_left_xy, pupil_right_xy : (N, 2) ndarray
        Pupil pixels linearly interpolated onto ``prep.t`` (NaN outside the eye recording).
    valid_left, valid_right : (N,) bool ndarray
        The eye tracker's validity at the nearest half (> 0.5 after interpolation) and finite pupils.
    """
    e = prep.eye
    left_xy, right_xy = filtered_pupils(prep)

    def on_t(x):
        return np.interp(prep.t, e["t"], x, left=np.nan, right=np.nan)

    pl = np.stack([on_t(left_xy[:, 0]), on_t(left_xy[:, 1])], -1)
    pr = np.stack([on_t(right_xy[:, 0]), on_t(right_xy[:, 1])], -1)
    vl = (np.interp(prep.t, e["t"], e["valid_left"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pl).all(1)
    vr = (np.interp(prep.t, e["t"], e["valid_right"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pr).all(1)
    return pl, pr, vl, vr


def recording_gaze(prep: PreparedRecording, context: SessionContext, config: AnalysisConfig | None = None):
    """Per-sample gaze (``juggle_analysis.gaze.compute_gaze``) on the Optotrak samples, or None when
    there is no calibration or no eye data. Kept isolated: the one place the gaze stage is wired."""
    if context.calibration is None or prep.eye is None:
        return None
    from .gaze import compute_gaze

    hm = context.markers["head"]
    pl, pr, vl, vr = pupils_on_markers(prep)
    anthropometry = context.anthropometry or DEFAULT_ANTHROPOMETRY
    return compute_gaze(
        prep.markers[hm[0]],
        prep.markers[hm[1]],
        prep.markers[hm[2]],
        pl,
        pr,
        vl,
        vr,
        context.calibration,
        context.apparatus.tilt_deg,
        anthropometry,
    )


def _gaze_metrics(
    prep: PreparedRecording, context: SessionContext, event_times: np.ndarray, config: AnalysisConfig | None = None
):
    """Gaze columns per event (row k: the flight k−1 → k; row 0 NaN) or None without calibration."""
    gdf = recording_gaze(prep, context, config)
    if gdf is None:
        return None
    from .gaze import flight_gaze_metrics

    puck = prep.markers[context.markers["puck"]]
    fm = flight_gaze_metrics(prep.t, gdf, puck, event_times)
    if "impact_index" in fm.columns:
        fm = fm.set_index("impact_index")
    return fm.reindex(range(len(event_times)))


def analyze_prepared(
    prep: PreparedRecording, context: SessionContext, config: AnalysisConfig | None = None, gaze: bool = True
):
    """Impacts, cycle table and selection from a ``PreparedRecording``. Returns (impacts, cycles)."""
    cfg = config or AnalysisConfig()
    sc = prep.sidecar
    puck_label = context.markers.get("puck")
    if prep.puck_xy is None:
        raise NoPuckError(
            f"recording has no puck marker {puck_label!r}: impacts cannot be detected (markers: {sorted(prep.markers)})"
        )
    if prep.mu is None:
        raise ValueError(
            "recording lacks the arm tip markers "
            f"{context.markers.get('arm_left_tip')!r}/{context.markers.get('arm_right_tip')!r}"
        )
    if not np.isfinite(prep.puck_xy).all(axis=1).any():
        raise NoPuckError(f"the puck marker {puck_label!r} is never visible: impacts cannot be detected")
    app = context.apparatus
    fast = prep.arm_kin.get(cfg.filter.arm_impact_cutoff_hz)
    if fast is None:
        raise ValueError(
            "prepared recording lacks the arm signals at arm_impact_cutoff_hz; prepare it with the same configuration"
        )
    kin = ArmKinematics(
        prep.mu["left"], prep.mu["right"], fast["left"][1], fast["right"][1], fast["left"][2], fast["right"][2]
    )
    try:
        res = detect_impacts(prep.t, prep.puck_xy, kin, app, cfg.impacts)
    except ValueError as exc:
        raise NoPuckError(str(exc)) from exc
    meta = {
        "subject": sc.get("subject"),
        "session": sc.get("session"),
        "run": sc.get("run"),
        "tempo_ms": sc.get("tempo_ms"),
        "vision": bool(sc.get("vision", True)),
    }
    eye = None if prep.eye is None else (prep.eye["t"], prep.eye["valid_left"], prep.eye["valid_right"])
    gm = _gaze_metrics(prep, context, res.events["time_s"].to_numpy(), cfg) if gaze else None
    v = {s: np.rad2deg(prep.dmu[s]) for s in ("left", "right")}
    a = {s: np.rad2deg(prep.ddmu[s]) for s in ("left", "right")}
    ak = prep.arm_kin[cfg.filter.arm_activity_cutoff_hz]
    av = {s: np.rad2deg(ak[s][1]) for s in ("left", "right")}
    aa = {s: np.rad2deg(ak[s][2]) for s in ("left", "right")}
    cyc = build_cycle_table(
        res,
        prep.t,
        v,
        a,
        app.g_eff,
        meta,
        eye=eye,
        gaze_metrics=gm,
        rest_velocity_dps=cfg.metrics.rest_velocity_dps,
        rest_acceleration_dps2=cfg.metrics.rest_acceleration_dps2,
        activity_v_dps=av,
        activity_a_dps2=aa,
        activity_min_burst_samples=int(round(cfg.metrics.activity_min_burst_s * prep.rate_hz)),
    )
    tempo = sc.get("tempo_ms")
    if tempo is None:
        raise ValueError("juggling sidecar has no tempo_ms")
    cyc = select_cycles(cyc, float(tempo), meta["vision"], cfg.selection)
    extra = [c for c in cyc.columns if c not in CYCLE_COLUMNS]
    cyc = cyc[CYCLE_COLUMNS + extra]
    imp = res.events.copy()
    imp.insert(0, "run", meta["run"])
    imp.insert(0, "session", meta["session"])
    imp.insert(0, "subject", meta["subject"])
    return imp, cyc


def analyze_recording(
    recording, session_context: SessionContext, config: AnalysisConfig | None = None, gaze: bool = True
):
    """Analyse one juggling recording → (impacts DataFrame, cycles DataFrame) (module docstring).

    Raises ``NoPuckError`` (a ValueError) when the recording has no usable puck marker.
    """
    if hasattr(recording, "load_all"):  # io.Recording: also checks the Optotrak / eye lengths
        markers, eye, _ = recording.load_all()
    else:
        markers, eye = recording.load_markers(), recording.load_eye()
    prep = prepare_recording(markers, eye, recording.sidecar, session_context, config)
    return analyze_prepared(prep, session_context, config, gaze=gaze)


def recording_timeseries(
    recording,
    session_context: SessionContext,
    config: AnalysisConfig | None = None,
    t0: float = 0.0,
    duration_s: float = 10.0,
    prepared: PreparedRecording | None = None,
    gaze_table_theta_deg: np.ndarray | None = None,
) -> pd.DataFrame:
    """Fig. 8.2 excerpt (docs/design.md ``examples/fig_8_2_*.parquet``) from t0 for duration_s.

    Columns: time_s, arm_left_deg, arm_right_deg, puck_theta_deg, gaze_table_theta_deg (θ of the
    gaze–table intersection; NaN unless given, e.g. from the gaze stage), arm_left_dps,
    arm_right_dps, rest_left, rest_right (True when the arm is at rest by the activity criterion).
    The gaze column comes from ``recording_gaze`` when the context has a calibration, else NaN.
    """
    cfg = config or AnalysisConfig()
    if prepared is None:
        prepared = prepare_recording(
            recording.load_markers(), recording.load_eye(), recording.sidecar, session_context, cfg
        )
    p = prepared
    if p.mu is None:
        raise ValueError("recording lacks the arm tip markers")
    sel = (p.t >= t0) & (p.t < t0 + duration_s)
    th = polar(p.puck_xy)[0] if p.puck_xy is not None else np.full(p.t.size, np.nan)
    if gaze_table_theta_deg is None:
        gdf = recording_gaze(p, session_context, cfg)
        gz = np.full(p.t.size, np.nan) if gdf is None else gdf["gaze_table_theta_deg"].to_numpy(float)
    else:
        gz = np.asarray(gaze_table_theta_deg, float)
    out = {"time_s": p.t[sel]}
    for s in ("left", "right"):
        out[f"arm_{s}_deg"] = np.rad2deg(p.mu[s][sel])
    out["puck_theta_deg"] = np.rad2deg(th[sel])
    out["gaze_table_theta_deg"] = gz[sel]
    for s in ("left", "right"):
        out[f"arm_{s}_dps"] = np.rad2deg(p.dmu[s][sel])
    mc = cfg.metrics
    ak = p.arm_kin[cfg.filter.arm_activity_cutoff_hz]
    for s in ("left", "right"):
        act = activity_mask(
            np.rad2deg(ak[s][1]),
            np.rad2deg(ak[s][2]),
            mc.rest_velocity_dps,
            mc.rest_acceleration_dps2,
            int(round(mc.activity_min_burst_s * p.rate_hz)),
        )
        out[f"rest_{s}"] = (act == 0.0)[sel]
    return pd.DataFrame(out)
