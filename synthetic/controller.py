"""The juggling subject's controller and the simulation of one recording.

Model (SPEC §9; thesis Chapter 8, §9.3 Fig. 9.2):

* **Steady state per tempo** (:func:`steady_state`): the preferred radial
  impact distance r* of the puck centre and the tempo dt* fix the period-one
  orbit between the arms — the symmetric parabola whose velocity is normal
  to the arm at both ends (V_r = 0, §6.3.1), with the puck touching the arm:
  aperture theta*, arm angle mu*, impact speed |v*|. The arm's local normal
  speed at impact is (1 - e)/(1 + e) |v*| (eq. 6.9), giving the angular
  speed mu_dot* at the contact distance.
* **Each impact k**, the subject plans the next impact on the other arm
  (predictive control from the puck tracked during flight k):
  - *where*: the deadbeat plan (:meth:`Controller._aim`) gives the arm angle
    whose normal turns the incoming velocity into the one that reaches the
    opposite steady impact point in dt_des; the subject applies a fraction
    ``aim_gain`` of the correction (``aim_gain_novision``, smaller, when the
    eyes were closed during the flight: no seen puck to re-aim from; the
    arms' re-aims are what desynchronise them, so the eyes-closed sync index
    is higher), plus aiming noise;
  - *when*: the predicted contact time of the tracked puck with the arm at
    that angle, plus timing noise (larger with the eyes closed);
  - *how fast* (**energy loop**): the deadbeat arm speed, with the energy
    replaced by the subject's estimate E_hat = E (1 + eps) (eps larger when
    the eyes were closed during the flight), applied with the fraction
    kappa = G / S around the learned steady speed (eq. 7.9); G < 0 is the
    subject's relative gain (``gain_vision`` / ``gain_novision``) and S the
    relative sensitivity of the deadbeat speed to the energy at this tempo
    (the subject's internal model), so that the energy-to-arm-speed gain is
    the subject's, not the tempo's; then motor noise (larger without vision);
  - the *metronome loop* sets dt_des from the phase error of the following
    impact to the nearest beep;
  - *learning*: the steady speed is re-learned as a low-pass of the deadbeat
    speed (clipped against wild plans) with the time constant
    ``steady_learn_tau_s`` in seconds (the same per second at every tempo);
    with the eyes closed the longer ``steady_learn_tau_novision_s``, starting
    from the value learned in the block's with-vision half (``base_scale0``);
  - *eyes closed* (thesis §8.4, §8.5): the subject plans from its internal
    model's prediction of the puck after the impact (Newton's law with the
    mean restitution, the incoming puck and its own arm speed), not from the
    seen puck, so its energy estimate errs by the restitution's variation
    (plus ``energy_noise_novision``); the speed the energy loop works around
    is the one that sends the predicted puck through the opposite impact
    point with the arm at the angle it actually uses
    (:meth:`Controller._speed_through`), not the deadbeat plan's re-aimed
    one; the heard/felt flight times are integrated into a speed offset
    (``timing_adapt_gain``): a short flight is answered by a faster arm (a
    stroke's immediate effect), scaled by the internal model |S_t| (the
    period-one orbits at the kept aperture, :meth:`_orbit_timing_sensitivity`),
    and by wider arms (``aperture_adapt_gain``, a steeper launch: at 400 ms a
    faster arm alone sends the puck higher up the arms on a flatter path);
  - *sensorless sustained mode* (eyes-closed blocks, thesis §3.4, §4.3
    eq. 3.19, §8.4; off by default, ``rhythm_weight_novision`` = 0, because
    the rhythm-timed strokes shortened the eyes-closed flights by 3-4 %):
    a share ``rhythm_weight_novision`` * w of the stroke
    timing comes from the rhythm (one period after the heard / felt impact,
    phase-locked to the beeps) instead of the predicted puck, the sustained
    part's speed is a proportional energy feedback from the noisy estimate,
    V = base (1 + G (E_hat/E* - 1)), instead of the deadbeat plan, and the
    impact is placed deeper in the deceleration (``accel_ratio_novision``,
    bounded inside the stable range); eyes closed, the planned speed
    correction around the steady speed saturates at
    ``speed_correction_limit_novision`` (relative);
  - the sinusoid re-planned at an impact takes over after the sensorimotor
    delay ``replan_delay_s`` and its blend is over the same margin before the
    next impact, so the arm's acceleration at impact is the planned one;
    with vision the re-plan is a correction superimposed on the rhythm
    (position blend), eyes closed the oscillator's centre, amplitude and
    phase are modulated (trajectories.SineChain "oscillator" blend: the
    amplitude and phase tuning of eq. 7.8, done continuously, at an even
    rate through the blend). Measured in the closed loop (9 subjects
    x 2 eyes-closed 400-ms recordings, coupled arms): selected cycles with a
    near stop of the arm (the activity criterion of SPEC §4.7) are 0.8 %
    with the oscillator blend against 7.9 % with the position blend -- not
    a property of the blend in isolation (a single late re-plan can stall
    either), so it is a modelling choice checked on its outcome (the
    eyes-closed activity period is the higher one at 400 ms too, Fig. 8.4);
  - *bimanual coupling*: the other arm's sinusoid centre follows the coming
    impact's re-aim by ``aim_coupling`` (with vision, 0: each arm aimed at
    the seen puck) or ``aim_coupling_novision`` (eyes closed, 1: the arms
    move as one unit, intrinsic in-phase coordination, §8.4). Uncoupled
    re-aims made in the short blends of fast tempi desynchronise the arms
    most at 400 ms; coupled, the eyes-closed sync index falls with the tempo
    from 400 ms on, and the coupled arm's extra motion is part of the
    eyes-closed energy expense (Fig. 8.6).
* **The table the subject knows** (:meth:`Controller._set_model`, :meth:`Controller._learn_table`):
  the plan is built on the subject's internal model of the table, its estimates of the mean e
  and of g_eff, which start at the reference table's (``[apparatus]`` of the packaged defaults,
  :func:`reference_apparatus`) and follow the table's first-order with time constants in seconds
  of seen flight (``table_learn_tau_e_s``, ``table_learn_tau_g_s``); the population's parameters
  are stated for the reference table and the few that are not already relative to the task are
  scaled by it: r* with the arm length (:func:`task_r_star`), the angular ones with the aperture
  theta* / theta*_ref, the sustained impact acceleration as its fraction of gamma_stat (eq. 4.20).
  On the reference table every factor is 1 and nothing is learned.
* **Intermittent mode** (discrete generator): one minimum-jerk stroke whose
  bell-shaped velocity peaks at the predicted impact with the planned speed,
  then a pause and a return to the ready position, then rest.
* **Sustained mode** (CPG): both arms follow sinusoids at w = pi/dt* with
  the same-sign angular velocities (sync +1); the impact is placed a fixed
  phase ``impact_phase_deg`` after the velocity peak, so the impact
  acceleration |mu''| = omega mu_dot* tan(phase) is more negative at fast
  tempi (Fig. 8.7; the thesis ties the robust mode to the delays weighing
  more at fast tempi, §8.3.4, §8.4), bounded below 1.9 gamma_stat (the
  stable range of eq. 3.19; eq. 4.20 in the local normal coordinate
  S = s/sin(theta), §7.3.2);
  amplitude and phase are re-planned each half-cycle (the modulation of
  eq. 7.8) and joined by smooth blends.
* **Mode choice**: weight w on the sustained plan (subject.sustained_weight);
  in the transition band the arm follows w*sustained + (1-w)*intermittent.
* **Lapses** (rate per impact): mistimed stroke (large timing error), weak or
  missed stroke, frozen arm; drops (the puck falls out, leaves past the tips,
  or stalls) and a puck rattling low in the wedge (picked up) are followed by a pause
  and a relaunch throw from the left arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import brentq

from .config import load_defaults
from .physics import NSIGN, PUSH, Apparatus, Wiper, arm_frame, arm_point_velocity, newton_impact
from .subject import SubjectParams
from .trajectories import MixedArm, SineChain, StrokeChain

MJ_PEAK = 1.875  # peak / mean velocity of a minimum-jerk step


def _table_kwargs(cls, d: dict, table: str) -> dict:
    """Keyword arguments of dataclass ``cls`` from a config table (lists become tuples);
    a missing or unknown key is a ValueError naming the table."""
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(d) - set(names))
    missing = [n for n in names if n not in d]
    if unknown or missing:
        raise ValueError(f"config [{table}]: unknown keys {unknown}, missing keys {missing}")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


@dataclass(frozen=True)
class ControllerParams:
    """The planner's fixed parts, the same for every subject: the ``[controller]`` table of the
    generator configuration (``synthetic/defaults.toml``, where each value is documented with its
    unit). Build with :meth:`from_dict` (every key required, unknown keys rejected) or
    :meth:`defaults`."""

    vision_window_frac: float
    vision_open_frac: float
    aim_limit_deg: float
    speed_through_range: tuple[float, float]
    learn_target_range: tuple[float, float]
    base_scale_range: tuple[float, float]
    timing_flight_tol_frac: float
    timing_bias_limit: float
    aperture_bias_limit_deg: float
    arm_speed_range: tuple[float, float]
    min_plan_lead_s: float
    lapse_kinds: tuple[str, ...]
    lapse_probabilities: tuple[float, ...]
    lapse_mistime_s: tuple[float, float]
    lapse_weak_factor: tuple[float, float]
    impact_phase_max_deg: float
    accel_factor_max: float
    stroke_reposition_deg: float
    stroke_stretch_range: tuple[float, float]
    move_margin_s: float
    prep_duration_s: tuple[float, float]
    min_stroke_deg: float
    stroke_duration_bounds_s: tuple[float, float]
    return_margin_s: float
    return_min_s: float
    ready_noise_deg: float
    replan_delay_max_frac: float
    blend_min_s: float
    rest_delay_s: float
    rest_duration_s: float
    rest_sine_delay_s: float
    rest_sine_duration_s: float
    energy_gain_error_scale_novision: float
    energy_gain_error_power: float
    lever_arm_novision: float
    energy_linearisation_min_speed_frac: float
    deadbeat_min_contact_frac: float
    lever_arm_deadzone_novision: float
    aim_noise_factor_novision: float
    r_star_tempo_exponent: float
    r_star_tempo_exponent_novision: float
    r_star_novision_factor: float
    table_learn_tau_e_s: float
    table_learn_tau_g_s: float
    familiarisation_s: float
    model_refresh_tol: float
    aperture_energy_gain_novision: float
    aperture_flight_gain_novision: float
    tangential_restitution_known: bool
    learn_experienced_restitution: bool
    orbit_sensitivity_vision: bool
    oscillator_ramp_frac: float
    preferred_period_s: float
    tempo_bias_exponent: float

    @classmethod
    def from_dict(cls, d: dict) -> ControllerParams:
        """From the ``[controller]`` table; a missing or unknown key is a ValueError."""
        kw = _table_kwargs(cls, d, "controller")
        if len(kw["lapse_kinds"]) != len(kw["lapse_probabilities"]):
            raise ValueError("config [controller]: lapse_kinds and lapse_probabilities differ in length")
        if kw["energy_gain_error_scale_novision"] < 0:
            raise ValueError("config [controller]: energy_gain_error_scale_novision must be >= 0 (0 = off)")
        for key in (
            "lever_arm_novision",
            "lever_arm_deadzone_novision",
            "aim_noise_factor_novision",
            "energy_linearisation_min_speed_frac",
            "deadbeat_min_contact_frac",
            "r_star_tempo_exponent",
            "r_star_tempo_exponent_novision",
            "familiarisation_s",
            "tempo_bias_exponent",
        ):
            if kw[key] < 0:
                raise ValueError(f"config [controller]: {key} must be >= 0")
        if not kw["preferred_period_s"] > 0:
            raise ValueError("config [controller]: preferred_period_s must be > 0")
        if not kw["r_star_novision_factor"] > 0:
            raise ValueError("config [controller]: r_star_novision_factor must be > 0")
        if not 0.0 < kw["oscillator_ramp_frac"] <= 0.5:
            raise ValueError("config [controller]: oscillator_ramp_frac must be in (0, 0.5]")
        if kw["energy_gain_error_power"] <= 0:
            raise ValueError("config [controller]: energy_gain_error_power must be > 0")
        return cls(**kw)

    @classmethod
    def defaults(cls) -> ControllerParams:
        """The values of ``synthetic/defaults.toml``."""
        return cls.from_dict(load_defaults()["controller"])


@dataclass
class SteadyState:
    """Period-one steady state of one tempo (SI units, radians)."""

    tempo_s: float
    theta_c: float  # |polar angle| of the puck centre at impact
    r_c: float  # radial distance of the puck centre at impact
    mu: float  # |arm angle| at impact
    s_contact: float  # contact distance along the arm
    speed: float  # |v| of the puck at impact
    arm_speed: float  # local normal arm speed at impact (eq. 6.9)
    mu_dot: float  # |angular speed| of the arm at impact
    energy: float  # g_eff*y + v^2/2 per unit mass
    e: float
    g: float  # g_eff

    def point(self, side: str) -> np.ndarray:
        """Puck centre at a steady impact on ``side``."""
        s = 1.0 if side == "left" else -1.0
        return np.array([-s * self.r_c * math.sin(self.theta_c), self.r_c * math.cos(self.theta_c)])

    def arm_angle(self, side: str) -> float:
        return self.mu if side == "left" else -self.mu

    def out_velocity(self, side: str) -> np.ndarray:
        """Post-impact velocity leaving ``side`` on the orbit."""
        a = self.r_c * math.sin(self.theta_c)
        s = 1.0 if side == "left" else -1.0
        return np.array([s * 2 * a / self.tempo_s, self.g * self.tempo_s / 2])


def steady_state(
    app: Apparatus, r_star: float, tempo_s: float, e: float | None = None, g: float | None = None
) -> SteadyState:
    """Period-one orbit with the puck centre at distance r_star from the
    origin at impact and flight time tempo_s (see module doc). ``e``, ``g``: the
    restitution and in-plane gravity (m/s^2) of the orbit (default: the
    apparatus's; the subject's internal estimates for its planned orbit)."""
    g = app.g_eff if g is None else g
    e = app.restitution if e is None else e
    PL = app.pivot("left")
    T = tempo_s

    def arm_mu(th):
        a = r_star * math.sin(th)
        return math.atan(g * T * T / (4 * a))

    def f(th):
        Q = np.array([-r_star * math.sin(th), r_star * math.cos(th)])
        mu = arm_mu(th)
        u, n = arm_frame(mu, "left")
        return float((Q - PL) @ n) - app.radius

    th = brentq(f, math.radians(0.5), math.radians(89.0), xtol=1e-13)
    mu = arm_mu(th)
    Q = np.array([-r_star * math.sin(th), r_star * math.cos(th)])
    u, n = arm_frame(mu, "left")
    s = float((Q - PL) @ u)
    a = r_star * math.sin(th)
    speed = math.hypot(2 * a / T, g * T / 2)
    arm_speed = (1 - e) / (1 + e) * speed
    ss = SteadyState(T, th, r_star, mu, s, speed, arm_speed, arm_speed / s, g * Q[1] + 0.5 * speed * speed, e, g)
    return ss


def steady_state_at_angle(
    app: Apparatus, theta: float, tempo_s: float, e: float | None = None, g: float | None = None
) -> SteadyState:
    """Period-one orbit with flight time ``tempo_s`` whose impacts are at the polar angle
    ``theta`` (rad, of the puck centre from the vertical, table frame): the inverse of
    :func:`steady_state` in the radial distance. On a table of the thesis's design the angle
    falls as the orbit moves up the arms (thesis §8.3.1, eqs. 6.11-6.12); the orbit is sought on
    that branch, above the distance at which the angle is largest.

    Parameters
    ----------
    app : Apparatus
    theta : float
        Polar angle of the puck centre at impact (rad).
    tempo_s : float
        Flight time between impacts (s).
    e, g : float, optional
        Restitution and in-plane gravity (m/s^2), as in :func:`steady_state`.

    Returns
    -------
    SteadyState
        Its ``energy`` (m^2/s^2) is the mid-flight energy a juggler keeping this flight time and
        impact angle has, the quantity of Table 8.3.

    Raises
    ------
    ValueError
        If no orbit of this tempo has its impacts at ``theta``.

    Examples
    --------
    >>> app = reference_apparatus()
    >>> ss = steady_state(app, 0.56, 0.8)
    >>> abs(steady_state_at_angle(app, ss.theta_c, 0.8).r_c - 0.56) < 1e-9
    True
    """

    def th(r):
        return steady_state(app, r, tempo_s, e, g).theta_c

    grid = np.linspace(0.05, 3.0, 60) * app.arm_length_m
    vals = []
    for r in grid:
        try:
            vals.append(th(r))
        except ValueError:
            vals.append(-math.inf)
    i = int(np.argmax(vals))
    lo, hi = grid[i], grid[-1]
    if not th(hi) <= theta <= vals[i]:
        raise ValueError(
            f"no period-one orbit of flight time {tempo_s} s has its impacts at {math.degrees(theta):.2f} deg "
            f"(range {math.degrees(th(hi)):.2f}-{math.degrees(vals[i]):.2f} deg on this table)"
        )
    r = brentq(lambda r: th(r) - theta, lo, hi, xtol=1e-13)
    return steady_state(app, r, tempo_s, e, g)


def _gamma_stat(ss: SteadyState) -> float:
    """|gamma_stat| of eq. 4.20 for the orbit's e, in the arm's angular coordinate (rad/s^2): the
    middle of the stable range (0, 2 gamma_stat) of the impact acceleration (eq. 3.19), with the
    gravity along the arm's normal g_eff sin(mu*) at the contact distance (§7.3.2)."""
    e = ss.e
    return (1 + e * e) / (1 + e) ** 2 * ss.g * math.sin(ss.mu) / ss.s_contact


def error_dependent_fraction(kappa: float, rel_error: float, scale: float, power: float = 2.0) -> float:
    """Fraction of the deadbeat correction applied for a relative energy error.

    ``kappa`` at small errors, rising towards 1 (the full deadbeat correction) as the error grows:
    ``kappa + (1 - kappa) * x**p / (1 + x**p)`` with ``x = |rel_error| / scale``, halfway at
    ``|rel_error| = scale``. ``scale <= 0`` switches it off (``kappa`` whatever the error).

    Parameters
    ----------
    kappa : float
        The linear loop's fraction (1), in [0, 1].
    rel_error : float
        Estimated relative energy error E_hat / E* - 1 (1).
    scale : float
        Relative error at which the fraction is halfway from ``kappa`` to 1 (1).
    power : float
        Steepness p of the rise (1).

    Returns
    -------
    float
        The fraction, in [kappa, 1).

    Examples
    --------
    >>> round(error_dependent_fraction(0.3, 0.2, 0.2), 6)
    0.65
    >>> error_dependent_fraction(0.3, 0.2, 0.0)
    0.3
    """
    if scale <= 0.0:
        return kappa
    x = abs(rel_error) / scale
    s = x**power / (1.0 + x**power)
    return kappa + (1.0 - kappa) * s


def reference_apparatus() -> Apparatus:
    """The table the population's parameters are stated for: ``[apparatus]`` of the packaged
    ``synthetic/defaults.toml`` (the lab's table, on which the defaults reproduce Chapter 8). On it
    every task-relative parameter equals its stated value, and its e and g_eff are the subject's
    prior for a new table."""
    return Apparatus.from_dict(load_defaults()["apparatus"])


def task_r_star(r_star_m: float, app: Apparatus, ref: Apparatus) -> float:
    """The subject's radial impact distance on ``app`` (m): ``r_star_m`` is stated for the
    reference table's arms and scales with the arm length (the same place along the arm)."""
    return r_star_m * app.arm_length_m / ref.arm_length_m


def orbit_restitution(app: Apparatus, speed: float) -> float:
    """The table's mean restitution at the impacts of a period-one orbit whose impact speed is
    ``speed`` (m/s): e at the normal approach speed relative to the arm, 2 |v*| / (1 + e) (the
    puck's |v*| plus the arm's (1 - e)/(1 + e) |v*|, eq. 6.9), solved for e by fixed-point
    iteration (:meth:`Apparatus.restitution_at`; the table's e itself when the restitution does
    not depend on the speed).

    Examples
    --------
    >>> app = reference_apparatus()
    >>> e = orbit_restitution(app, 1.0)
    >>> abs(e - app.restitution_at(app.restitution, 2.0 / (1.0 + e))) < 1e-12
    True
    """
    e = app.restitution
    for _ in range(100):
        e_new = app.restitution_at(app.restitution, 2.0 * speed / (1.0 + e))
        if abs(e_new - e) < 1e-14:
            return e_new
        e = e_new
    return e


def familiarised_table(
    app: Apparatus, ref: Apparatus, params: ControllerParams, e_table: float | None = None
) -> tuple[float, float]:
    """The subject's estimates of the table's mean restitution and g_eff when a session starts.

    The subjects acquaint themselves with the task before the first session (thesis §8.2.1: 15
    minutes), starting from the reference table's values (the prior) and learning as in a block
    (:meth:`Controller._learn_table`, first order with the time constants ``table_learn_tau_e_s``
    and ``table_learn_tau_g_s``) for ``familiarisation_s`` seconds of juggling:
    x_hat = x + (x_prior - x) exp(-t_fam / tau). With ``familiarisation_s`` = 0 a session starts
    from the prior.

    Parameters
    ----------
    app : Apparatus
        The table juggled on.
    ref : Apparatus
        The reference table (the prior).
    params : ControllerParams
        ``familiarisation_s`` (s) and the two time constants (s).
    e_table : float, optional
        The mean restitution the subject experiences on ``app`` (:func:`orbit_restitution` at the
        session's first orbit); default the table's ``restitution``.

    Returns
    -------
    (float, float)
        The estimated restitution (1) and g_eff (m/s²).

    Examples
    --------
    >>> ref = reference_apparatus()
    >>> familiarised_table(ref, ref, ControllerParams.defaults()) == (ref.restitution, ref.g_eff)
    True
    """
    t = params.familiarisation_s
    e_x = app.restitution if e_table is None else float(e_table)
    e = e_x + (ref.restitution - e_x) * math.exp(-t / params.table_learn_tau_e_s)
    g = app.g_eff + (ref.g_eff - app.g_eff) * math.exp(-t / params.table_learn_tau_g_s)
    return e, g


def preferred_distance(r_star: float, tempo_s: float, vision: bool, params: ControllerParams) -> float:
    """The radial impact distance (m) a subject juggles at, at one tempo and vision condition.

    ``r_star`` is its distance at the 1-s tempo with vision (``r_star_m``, scaled to the table by
    :func:`task_r_star`); at the tempo T it is r_star (T / 1 s)^(-alpha), alpha
    ``r_star_tempo_exponent`` with vision (impacts further up the arms at fast tempi), and eyes
    closed c r_star (T / 1 s)^(-alpha_nv), alpha_nv ``r_star_tempo_exponent_novision`` and c
    ``r_star_novision_factor``; by default 0.12, 0.07 and 1.05 (0, 0 and 1: one distance): Table
    8.1's flight times and angles imply distances that fall with the period (docs/model-measurements.md
    section 7, "The impact distance by tempo").

    Parameters
    ----------
    r_star : float
        Distance at the 1-s tempo with vision (m).
    tempo_s : float
        The tempo (s).
    vision : bool
        With vision (True) or eyes closed.
    params : ControllerParams
        ``r_star_tempo_exponent``, ``r_star_tempo_exponent_novision`` and
        ``r_star_novision_factor`` (all dimensionless).

    Returns
    -------
    float
        The distance (m).

    Examples
    --------
    >>> prm = ControllerParams.defaults()
    >>> round(preferred_distance(0.56, 0.4, True, prm), 4)  # 0.56 x 2.5^0.12
    0.6251
    >>> round(preferred_distance(0.56, 1.0, False, prm), 3)  # 1.05 x 0.56
    0.588
    """
    if vision:
        return r_star * tempo_s ** (-params.r_star_tempo_exponent)
    return params.r_star_novision_factor * r_star * tempo_s ** (-params.r_star_tempo_exponent_novision)


# --------------------------------------------------------------- recording
@dataclass
class Segment:
    """Puck motion t in [t0, t1): parabola from (p0, v0) at t0."""

    t0: float
    t1: float
    p0: np.ndarray
    v0: np.ndarray


@dataclass
class RecordingSim:
    duration_s: float
    tempo_ms: float
    vision: bool
    weight: float
    mode: str
    segments: list
    impacts: list  # dicts, one per arm impact
    events: list  # dicts, every event (impact, frame, lost, launch)
    arms: dict
    beeps: np.ndarray
    eyes_open: list  # (t0, t1) intervals with the eyes open
    steady: SteadyState
    app: Apparatus
    extra: dict = field(default_factory=dict)


def _intervals(rng, duration, rate, dur_lo, dur_hi):
    """Poisson-process intervals (t0, t1) of random length in [dur_lo, dur_hi]."""
    out, t = [], 0.0
    if rate <= 0:
        return out
    while True:
        t += rng.exponential(1.0 / rate)
        if t >= duration:
            return out
        d = rng.uniform(dur_lo, dur_hi)
        out.append((t, min(t + d, duration)))
        t += d


def _complement(intervals, duration):
    out, t = [], 0.0
    for a, b in intervals:
        if a > t:
            out.append((t, a))
        t = max(t, b)
    if t < duration:
        out.append((t, duration))
    return out


def _union(intervals):
    """Sorted, non-overlapping union of (t0, t1) intervals."""
    out = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _open_fraction(intervals, a, b):
    tot = 0.0
    for x, y in intervals:
        lo, hi = max(x, a), min(y, b)
        if hi > lo:
            tot += hi - lo
    return tot / max(b - a, 1e-9)


def mode_label(w: float) -> str:
    return "sustained" if w >= 0.75 else ("intermittent" if w <= 0.25 else "intermediate")


class Controller:
    """The subject's planner for one recording (see module doc)."""

    def __init__(
        self,
        app: Apparatus,
        subj: SubjectParams,
        ss: SteadyState,
        vision: bool,
        weight: float,
        beeps: np.ndarray,
        eyes_open: list,
        rng: np.random.Generator,
        base_scale0: float | None = None,
        timing_bias0: float | None = None,
        params: ControllerParams | None = None,
        reference: Apparatus | None = None,
    ):
        self.app, self.subj, self.vision = app, subj, vision
        self.prm = ControllerParams.defaults() if params is None else params
        # the internal model's tangential restitution at the arms (1: eq. 5.2's frictionless contact);
        # with a spinning puck (arm_friction) that of a spinless disc that rolls off, 1 / (1 + k)
        e_t = 1.0 / (1.0 + app.puck_inertia_factor) if app.arm_friction > 0.0 else app.tangential_restitution
        self.e_t = e_t if self.prm.tangential_restitution_known else 1.0
        self.w = weight
        self.beeps = beeps
        self.eyes_open = eyes_open
        self.rng = rng
        self.T = ss.tempo_s
        self.omega = math.pi / self.T
        # the period the subject aims its flights at: at tempi faster than a preferred period
        # T_pref, the tempo drawn towards it, dt* (T_pref / dt*)^b (b = ``tempo_bias_exponent``;
        # 0 = the tempo itself); at slower tempi the tempo
        self.T_aim = self.T * max(self.prm.preferred_period_s / self.T, 1.0) ** self.prm.tempo_bias_exponent
        # the table the population's parameters are stated for, and the subject's steady state
        # there at this tempo: the task-relative parameters are scaled by this table's steady state
        # against that one (:meth:`_set_model`), 1 on the reference table itself
        self.ref = reference_apparatus() if reference is None else reference
        self.ss_ref = steady_state(self.ref, preferred_distance(subj.r_star_m, self.T, vision, self.prm), self.T)
        # how a re-planned sinusoid takes over (trajectories.SineChain): with
        # vision, a visually guided correction superimposed on the rhythm
        # (position blend); eyes closed, with no seen target to correct
        # towards, the oscillator's own centre, amplitude and phase are
        # modulated (eq. 7.8, continuously)
        self.blend = {"blend": "position" if vision else "oscillator"}
        # bimanual coupling of the re-aims (sustained plan): with vision each
        # arm is aimed at the seen puck on its own; eyes closed the arms move
        # as one coupled unit (intrinsic in-phase coordination, Swinnen 2002,
        # thesis §8.4), so the other arm's centre follows the aim correction
        self.coupling = min(max(subj.aim_coupling if vision else subj.aim_coupling_novision, 0.0), 1.0)
        # the subject's internal model of the table: the restitution and in-plane gravity of its
        # planned steady state ``ss`` (learned from the seen impacts, :meth:`_learn_table`)
        self.e_hat, self.g_hat = ss.e, ss.g
        self.t_last_event = None  # time of the last impact, launch or frame contact (learning clock)
        self.seen_flight = False  # were the eyes open during the flight from the last event?
        # eyes-closed block: the eyes are open while the subject (re)establishes the juggling
        # (``recording.eyes_open_until_steady_impacts``); it then juggles as with vision
        self.looking = False
        self._set_model(ss)
        self.chain = {s: StrokeChain(self.ready[s]) for s in ("left", "right")}
        self.sine = {s: SineChain(self.ready[s], self.prm.oscillator_ramp_frac) for s in ("left", "right")}
        self.arms = {s: MixedArm(self.chain[s], self.sine[s], weight) for s in ("left", "right")}
        self.timing_bias = 0.0  # rad/s, integral of the flight-time errors
        self.aim_bias = 0.0  # rad (+ = wider aperture), the same errors' integral on the aim
        self.s_plan = ss.s_contact  # contact distance along the arm of the last planned impact (m)
        if timing_bias0 is not None:
            self.timing_bias = float(timing_bias0)
        self.last_t = None
        self.closed_last = False
        # eyes closed, what the aperture's proportional terms answer (set by each plan): the
        # relative error of the energy estimate and of the flight just heard, (dt* - flight) / dt*
        self.energy_err = 0.0
        self.heard_flight_err = 0.0
        # weight of the sensorless (rhythm-timed) sustained plan, eyes-closed blocks only
        self.rhythm_w = 0.0 if vision else min(max(subj.rhythm_weight_novision, 0.0), 1.0) * weight
        # the steady speed learned in the previous recording of this tempo
        # (the with-vision half of the block), or the model's at a fresh start
        self.base_scale = 1.0 if base_scale0 is None else float(base_scale0)

    def _set_model(self, ss: SteadyState) -> None:
        """Take ``ss`` (the period-one orbit of the subject's internal model of the table) as the
        planned steady state, and derive from it the task-relative quantities of the plan.

        * ``k_aperture`` = theta*(this table) / theta*(reference table) at this tempo: the
          angular parameters (aim noise, aim limit, the learned aperture's gain and bound) are
          stated for the reference table and scale with the aperture the tempo needs here.
        * the sustained impact acceleration: ``impact_phase_deg`` places the impact a phase after
          the velocity peak *on the reference table*, |mu''| = omega mu_dot*_ref tan(phase); the
          subject keeps that acceleration's fraction of gamma_stat (eq. 4.20 for its own e, the
          middle of the stable range of eq. 3.19) on every table, within ``accel_factor_max``.
        * the deadbeat and orbit-timing sensitivities S and S_t of its internal model, and the S
          that the energy loop's fraction kappa = G / S divides by (``S_kappa``): with vision (when
          ``orbit_sensitivity_vision``) the deadbeat speed's sensitivity along the family of
          period-one orbits, else its sensitivity to the puck's speed at the steady impact point.
        """
        subj, prm, e = self.subj, self.prm, ss.e
        self.ss, self.g = ss, ss.g
        self.k_aperture = ss.theta_c / self.ss_ref.theta_c
        # sustained impact phase after the velocity peak: the CPG places the
        # impact a fixed phase ``impact_phase_deg`` after its velocity peak, so
        # the deceleration at impact, |mu''| = omega mu_dot tan(phi), grows with
        # the frequency: the impact is more robust (more negative acceleration,
        # eq. 3.19) at fast tempi, where the delays weigh most (§8.3.4, §8.4).
        # Eyes closed, the impact is deeper into the deceleration (tan(phi) x
        # ``accel_ratio_novision``; negative acceleration at impact is the
        # condition of sensorless control, §8.4). Either way the acceleration
        # is kept inside the stable range (0, 2) gamma_stat of eq. 3.19 (eq.
        # 4.20 in the local normal coordinate S = s/sin(theta), §7.3.2), as the
        # fraction of gamma_stat it has on the reference table
        tan_phi = math.tan(math.radians(min(max(subj.impact_phase_deg, 0.0), prm.impact_phase_max_deg)))
        tan_phi *= 1.0 if self.vision else subj.accel_ratio_novision
        ref = self.ss_ref
        mudd_ref = self.omega * ref.mu_dot * tan_phi  # |mu''| rad/s^2 on the reference table
        self.accel_factor = min(mudd_ref / _gamma_stat(ref), prm.accel_factor_max)  # |mu''| / gamma_stat
        mudd = self.accel_factor * _gamma_stat(ss)
        self.phi = math.atan2(mudd, self.omega * ss.mu_dot)
        self.amp_star = ss.mu_dot / (self.omega * math.cos(self.phi))
        self.D = subj.stroke_duration_s
        self.delta_star = ss.mu_dot * self.D / MJ_PEAK
        self.ready = {s: ss.arm_angle(s) - PUSH[s] * self.delta_star / 2 for s in ("left", "right")}
        self.S_db = self._deadbeat_sensitivity()
        self.S_orbit = self._deadbeat_sensitivity(along_orbits=True)
        self.S_kappa = self.S_orbit if (self.vision and prm.orbit_sensitivity_vision) else self.S_db
        self.S_kappa_seen = self.S_orbit if prm.orbit_sensitivity_vision else self.S_db
        self.S_t = self._orbit_timing_sensitivity()
        self.model_e, self.model_g = e, ss.g

    def _learn_table(self, t_now, hit_side, e_seen=None):
        """Learning the table (thesis §4.3: the mean e is easy to determine; the per-impact
        variation is the perturbation the loop rejects). The internal estimates of the mean
        restitution and of g_eff follow the table's first-order, with the time constants
        ``table_learn_tau_e_s`` and ``table_learn_tau_g_s`` in seconds of seen flight: at each impact
        that ends a seen flight (from the previous impact, launch or frame contact), x_hat <- x +
        (x_hat - x) exp(-dt/tau), dt the flight's duration, the exact solution of
        dx_hat/dt = (x - x_hat)/tau over it. Flights with the eyes closed, and the time between a
        drop and the relaunch, teach nothing. When an estimate has moved by more than
        ``model_refresh_tol`` (relative) from the one the plan is built on, the planned steady
        state is recomputed from the estimates (:meth:`_set_model`).

        The restitution learned is ``e_seen``, the table's mean e at the approach speed of the
        impact just made (``[physics] restitution_speed_exponent``: the e the subject experiences at
        the speeds it juggles at) when ``learn_experienced_restitution``, else the table's
        ``restitution`` (its e at the reference speed)."""
        t_prev, self.t_last_event = self.t_last_event, t_now
        if hit_side is None or t_prev is None or not self.seen_flight:
            return
        dt, prm, app = t_now - t_prev, self.prm, self.app
        e_x = e_seen if (e_seen is not None and prm.learn_experienced_restitution) else app.restitution
        self.e_hat = e_x + (self.e_hat - e_x) * math.exp(-dt / prm.table_learn_tau_e_s)
        self.g_hat = app.g_eff + (self.g_hat - app.g_eff) * math.exp(-dt / prm.table_learn_tau_g_s)
        tol = prm.model_refresh_tol
        if abs(self.e_hat / self.model_e - 1) > tol or abs(self.g_hat / self.model_g - 1) > tol:
            self._set_model(steady_state(app, self.ss.r_c, self.T, self.e_hat, self.g_hat))

    def _deadbeat_sensitivity(self, d=0.02, along_orbits=False):
        """Relative sensitivity (dV/V*)/(dE/E*) of the deadbeat arm speed to
        the puck energy on the steady orbit (central difference): the puck leaving the steady
        impact point with its speed changed, or, ``along_orbits``, the steady orbit scaled to the
        energy (E* (1 +- d): positions about the arms' mid-point x (1 +- d), velocities x
        sqrt(1 +- d); the wedge's orbits scale so, thesis §6.3, and an energy error meets the arm
        further up as it does: a puck with more energy flies higher in the wedge)."""
        ss = self.ss
        p = ss.point("left")
        v = ss.out_velocity("left")
        K = 0.5 * float(v @ v)
        out = []
        for sgn in (1, -1):
            if along_orbits:
                k = 1 + sgn * d
                pp, vv = p * k, v * math.sqrt(k)
            else:
                pp, vv = p, v * math.sqrt((K + sgn * d * ss.energy) / K)
            plan = self._aim(pp, vv, "right", self.T)
            if plan is None:
                raise ValueError(f"no deadbeat plan on the steady orbit of tempo {self.T} s (geometry?)")
            out.append(plan[1])
        S = (out[0] - out[1]) / ss.mu_dot / (2 * d)
        if not S < 0:
            raise ValueError(f"deadbeat arm speed does not decrease with the puck energy (S = {S})")
        return S

    def _orbit_timing_sensitivity(self, d=0.02):
        """d mu_dot* / d dt* (rad/s per s) along the period-one orbits with
        the arm angle at impact kept at mu*: a longer flight is the orbit
        higher in the wedge (larger r), which needs a faster arm. The
        subject's internal model for the slow impact-timing loop with the eyes
        closed, when the aim is not re-planned from a seen puck."""
        ss, app = self.ss, self.app
        out = []
        for sgn in (1, -1):
            T = self.T * (1 + sgn * d)

            def f(r, T=T):
                return steady_state(app, r, T, ss.e, ss.g).mu - ss.mu

            r = brentq(f, 0.3 * ss.r_c, 2.0 * ss.r_c, xtol=1e-12)
            out.append(steady_state(app, r, T, ss.e, ss.g).mu_dot)
        return (out[0] - out[1]) / (2 * d * self.T)

    # ------------------------------------------------------------ helpers
    def _contact_fixed(self, p, v, mu, side):
        """First contact time (tau > 0) of the parabola with a fixed arm."""
        k = NSIGN[side]
        P = self.app.pivot(side)
        c, s = math.cos(mu), math.sin(mu)
        A = -0.5 * self.g * k * s
        B = k * (v[0] * c + v[1] * s)
        C = k * ((p[0] - P[0]) * c + (p[1] - P[1]) * s) - self.app.radius
        disc = B * B - 4 * A * C
        if disc < 0 or A == 0:
            return None
        sq = math.sqrt(disc)
        r = sorted([(-B - sq) / (2 * A), (-B + sq) / (2 * A)])
        r = [x for x in r if x > 1e-4]
        return r[0] if r else None

    def _aim(self, p, v, side, t_des):
        """Deadbeat plan: the arm angle whose normal turns the incoming
        velocity into the one that reaches the opposite steady impact point in
        t_des, and the arm angular speed that gives it (eq. 5.2 with the
        subject's e), iterated on the contact point. Returns
        (mu, mu_dot_push, tau), or None when there is no contact or the contact lies nearer the
        pivot than ``deadbeat_min_contact_frac`` × s* (the caller then plans the steady impact)."""
        other = "right" if side == "left" else "left"
        q = self.ss.point(other)
        mu = self.ss.arm_angle(side)
        e = self.ss.e
        for _ in range(4):
            tau = self._contact_fixed(p, v, mu, side)
            if tau is None:
                return None
            pc = p + v * tau - np.array([0.0, 0.5 * self.g * tau * tau])
            vm = v - np.array([0.0, self.g * tau])
            vp = (q - pc) / t_des + np.array([0.0, 0.5 * self.g * t_des])
            # the normal that turns vm into vp: n // vp - e_t vm (the tangential part is scaled by
            # e_t, eq. 5.2 for e_t = 1)
            dv = vp - self.e_t * vm
            n = dv / np.linalg.norm(dv)
            mu = math.atan2(n[1], n[0]) if side == "left" else math.atan2(-n[1], -n[0])
        u, n = arm_frame(mu, side)
        s_c = float((pc - self.app.pivot(side)) @ u)
        sn = (float(vp @ n) + e * float(vm @ n)) / (1 + e)
        if s_c < self.prm.deadbeat_min_contact_frac * self.ss.s_contact:
            # a contact this near the pivot would need many times the steady angular speed
            return None
        return mu, sn / max(s_c, 0.05), tau

    def _aim_through(self, p, v, side, V, mu_start):
        """Arm angle at which an impact at angular speed V (pushing) sends the
        puck through the opposite steady impact point (secant iterations on
        the miss distance; eq. 5.2 with the subject's e)."""
        q = self.ss.point("right" if side == "left" else "left")
        e, g = self.ss.e, self.g
        P = self.app.pivot(side)

        def miss(mu):
            tau = self._contact_fixed(p, v, mu, side)
            if tau is None:
                return None
            pc = p + v * tau - np.array([0.0, 0.5 * g * tau * tau])
            vm = v - np.array([0.0, g * tau])
            u, n = arm_frame(mu, side)
            s_c = float((pc - P) @ u)
            vp = newton_impact(vm, n, (V * s_c) * n, e, self.e_t)
            d = q - pc
            if abs(vp[0]) < 1e-6 or d[0] * vp[0] <= 0:
                return None
            tq = d[0] / vp[0]
            return vp[1] * tq - 0.5 * g * tq * tq - d[1]

        m0, m1 = mu_start, mu_start + 0.01
        f0, f1 = miss(m0), miss(m1)
        for _ in range(6):
            if f0 is None or f1 is None or f1 == f0:
                return None
            m2 = m1 - f1 * (m1 - m0) / (f1 - f0)
            if abs(m2 - m1) < 1e-6:
                return m2
            m0, f0, m1, f1 = m1, f1, m2, miss(m2)
        return m1 if f1 is not None else None

    def _speed_through(self, p, v, side, mu, V0):
        """Arm angular speed (pushing) at which an impact with the arm held at
        angle mu sends the puck through the opposite steady impact point
        (secant iterations on the miss distance; eq. 5.2 with the subject's
        e). The eyes-closed plan: the stroke's angle is not re-aimed from a
        seen puck, so the speed is what brings the puck back. None if the
        iterations fail."""
        q = self.ss.point("right" if side == "left" else "left")
        e, g = self.ss.e, self.g
        tau = self._contact_fixed(p, v, mu, side)
        if tau is None:
            return None
        pc = p + v * tau - np.array([0.0, 0.5 * g * tau * tau])
        vm = v - np.array([0.0, g * tau])
        u, n = arm_frame(mu, side)
        s_c = float((pc - self.app.pivot(side)) @ u)
        d = q - pc

        def miss(V):
            vp = newton_impact(vm, n, (V * s_c) * n, e, self.e_t)
            if abs(vp[0]) < 1e-6 or d[0] * vp[0] <= 0:
                return None
            tq = d[0] / vp[0]
            return vp[1] * tq - 0.5 * g * tq * tq - d[1]

        v0, v1 = V0, V0 * 1.05
        f0, f1 = miss(v0), miss(v1)
        for _ in range(8):
            if f0 is None or f1 is None or f1 == f0:
                return None
            v2 = v1 - f1 * (v1 - v0) / (f1 - f0)
            if abs(v2 - v1) < 1e-7:
                return v2
            v0, f0, v1, f1 = v1, f1, v2, miss(v2)
        return v1 if f1 is not None else None

    def _phase_error(self, t):
        if self.beeps.size == 0:
            return 0.0
        i = np.searchsorted(self.beeps, t)
        cands = self.beeps[max(i - 1, 0) : i + 1]
        d = t - cands
        return float(d[np.argmin(np.abs(d))])

    # ------------------------------------------------------------ planning
    def plan(self, t_now, p, v, side, hit_side, v_pred=None, e_seen=None):
        """Plan the next impact of ``side`` after an event at ``t_now``.

        Parameters
        ----------
        t_now : float
            Time of the event (s).
        p, v : (2,) ndarray
            Puck position (m) and velocity (m/s) leaving the event, table frame.
        side : {'left', 'right'}
            The arm that makes the coming impact.
        hit_side : {'left', 'right'} or None
            The arm of the event just made (None after a launch or a frame contact).
        v_pred : (2,) ndarray, optional
            The post-impact velocity the subject's internal model predicts (Newton's law with the
            mean restitution, the incoming puck and its own arm speed: efference copy and the heard
            / felt impact, thesis §8.4); used instead of the seen velocity when the eyes are closed
            during the flight.
        e_seen : float, optional
            The table's mean restitution at the approach speed of the impact just made (what the
            subject learns the table's e from, :meth:`_learn_table`).

        Returns
        -------
        dict
            The plan, for the truth: ``t_pred`` (s), ``mu_plan`` (rad), ``v_plan`` (rad/s),
            ``lapse``, ``energy_est`` (m²/s²), ``t_des`` (s), ``base_scale``, ``vd_scale``, and the
            internal estimates of the table after this event, ``table_e`` and ``table_g`` (m/s²).
        """
        subj, rng = self.subj, self.rng
        other = "right" if side == "left" else "left"
        self._learn_table(t_now, hit_side, e_seen)
        vis = self._eyes_open_during(t_now)  # the estimate is good when the eyes were open during the flight
        self.seen_flight = vis
        if not vis and v_pred is not None:
            # eyes closed: the subject plans from its prediction of the puck, whose error is the
            # restitution's variation (a noisy estimate of the energy whose reliability dilutes the
            # observed energy-loop slope)
            v = np.asarray(v_pred, float)
        en_sd = subj.energy_noise_vision if vis else subj.energy_noise_novision
        # noisy estimate of the puck state: relative energy error on the kinetic part
        E = self.g * p[1] + 0.5 * float(v @ v)
        E_hat = E * (1 + en_sd * rng.standard_normal())
        t_des = self._metronome_target(t_now, p, v, side)
        self.energy_err = E_hat / self.ss.energy - 1.0
        self.heard_flight_err = self._heard_flight_error(t_now, hit_side)
        plan, mu_imp, V_d, bias, t_pred = self._plan_aim(p, v, side, vis, t_des)
        rhythm = self.rhythm_w > 0.0 and not vis and hit_side is not None
        t_u = self._plan_timing(t_now, t_pred, vis, rhythm)
        self._learn_steady_speed(plan, V_d, vis)
        self._adapt_to_flight_times(t_now, hit_side, vis)
        V = self._energy_loop(E, E_hat, V_d, side, rhythm)
        lapse, t_u, V = self._lapse(t_u, V)
        V = min(max(V, self.prm.arm_speed_range[0] * self.ss.mu_dot), self.prm.arm_speed_range[1] * self.ss.mu_dot)
        t_u = max(t_u, t_now + self.prm.min_plan_lead_s)
        if lapse != "frozen":
            if self.w < 1.0:
                self._plan_stroke(side, t_now, t_u, mu_imp, V)
            if self.w > 0.0:
                self._plan_sine(side, other, t_now, t_u, mu_imp, V, bias)
        return {
            "t_pred": t_u,
            "mu_plan": mu_imp,
            "v_plan": V,
            "lapse": lapse,
            "energy_est": E_hat,
            "t_des": t_des,
            "base_scale": self.base_scale,
            "vd_scale": V_d / self.ss.mu_dot,
            "table_e": self.e_hat,
            "table_g": self.g_hat,
        }

    def _eyes_open_during(self, t_now):
        """Were the eyes open during the flight that starts at ``t_now``? Open for more than
        ``vision_open_frac`` of its first ``vision_window_frac`` dt*."""
        prm = self.prm
        return _open_fraction(self.eyes_open, t_now, t_now + prm.vision_window_frac * self.T) > prm.vision_open_frac

    def _metronome_target(self, t_now, p, v, side):
        """Metronome loop: the desired duration (s) of the flight after the coming impact,
        T_aim - k_m phi, which aims it at a beep (phi the phase error of the following impact, k_m
        ``metronome_gain``; T_aim the period the flights are aimed at, ``self.T_aim``)."""
        tau0 = self._contact_fixed(p, v, self.ss.arm_angle(side), side) or self.T
        ph = self._phase_error(t_now + tau0 + self.T)
        return self.T_aim - self.subj.metronome_gain * ph

    def _plan_aim(self, p, v, side, vis, t_des):
        """Where: the deadbeat aim at the opposite steady impact point from the tracked puck,
        applied with the partial gain ``aim_gain`` (``aim_gain_novision``), plus the learned
        aperture (eyes closed) and aiming noise, within ± ``aim_limit_deg`` of the steady angle.
        Eyes closed the aperture also has two proportional terms, off by default:
        ``aperture_flight_gain_novision`` × the relative error of the flight just heard (the
        integral's direction: a short flight widens it) and ``aperture_energy_gain_novision`` × the
        energy estimate's relative error (a puck with more energy widens it), in degrees on the
        reference table.
        Sets ``self.s_plan``, the contact distance along the arm of the planned impact (m), which
        the energy loop's lever-arm term uses.

        Returns
        -------
        plan : tuple or None
            The deadbeat plan (:meth:`_aim`).
        mu_imp : float
            Planned arm angle at impact (rad).
        V_d : float
            Deadbeat arm speed (rad/s); eyes closed, the speed through the opposite impact point
            with the arm at ``mu_imp`` (:meth:`_speed_through`) when it is plausible.
        bias : float
            The learned aperture, signed for this arm's angle (rad).
        t_pred : float
            Time to the predicted contact at ``mu_imp`` (s, from the event).
        """
        subj, ss, prm = self.subj, self.ss, self.prm
        mu_s = ss.arm_angle(side)
        plan = self._aim(p, v, side, t_des)
        mu_d, V_d, tau_d = (mu_s, ss.mu_dot, self.T) if plan is None else plan
        mu_imp = mu_s + (subj.aim_gain if vis else subj.aim_gain_novision) * (mu_d - mu_s)
        # eyes closed: the aperture learned from the heard flight times, signed for this arm's angle
        # (+ = wider aperture)
        bias = 0.0 if vis else (self.aim_bias if mu_s >= 0 else -self.aim_bias)
        if not vis:
            # the proportional terms of the aperture (off by default; docs/model-measurements.md section 13)
            d_ap = self.k_aperture * math.radians(
                prm.aperture_flight_gain_novision * self.heard_flight_err
                + prm.aperture_energy_gain_novision * self.energy_err
            )
            bias += d_ap if mu_s >= 0 else -d_ap
        mu_imp += bias
        aim_sd = subj.aim_noise_deg * (1.0 if vis else self.prm.aim_noise_factor_novision)
        mu_imp += math.radians(aim_sd) * self.k_aperture * self.rng.standard_normal()
        lim = math.radians(prm.aim_limit_deg) * self.k_aperture
        mu_imp = min(max(mu_imp, mu_s - lim), mu_s + lim)
        tau = self._contact_fixed(p, v, mu_imp, side) or tau_d
        pc = p + v * tau - np.array([0.0, 0.5 * self.g * tau * tau])
        self.s_plan = float((pc - self.app.pivot(side)) @ arm_frame(mu_imp, side)[0])
        if not vis:
            # eyes closed: the speed that brings the (predicted) puck back through the opposite
            # impact point with the arm at the angle it actually uses, rather than the deadbeat
            # plan's re-aimed one
            V_t = self._speed_through(p, v, side, mu_imp, ss.mu_dot)
            lo, hi = prm.speed_through_range
            if V_t is not None and lo * ss.mu_dot < V_t < hi * ss.mu_dot:
                V_d = V_t
        return plan, mu_imp, V_d, bias, tau

    def _plan_timing(self, t_now, tau, vis, rhythm):
        """When: the predicted contact time (s), partly replaced by the rhythm in the sensorless
        sustained mode, plus timing noise (larger with the eyes closed).

        Sensorless sustained control, eyes-closed blocks (thesis §3.4, §4.3 eq. 3.19, §8.4): the
        sustained (CPG) part of the plan is timed by the rhythm -- one period after the impact just
        heard / felt, phase-locked to the beeps with the metronome gain -- rather than by the
        predicted puck, so that a puck arriving off time meets the arm at another phase of its
        decelerating stroke (negative acceleration at impact); the weight of the rhythm is
        ``rhythm_weight_novision`` * w (intermediate behaviour: a blend; the aim stays the
        internal model's).
        """
        subj = self.subj
        t_pred = t_now + tau
        if rhythm:
            t_rh = t_now + self.T - subj.metronome_gain * self._phase_error(t_now)
            t_pred += self.rhythm_w * (t_rh - t_pred)
        t_sd = subj.timing_noise_vision_s if vis else subj.timing_noise_novision_s
        return t_pred + t_sd * self.rng.standard_normal()

    def _learn_steady_speed(self, plan, V_d, vis):
        """Learning the steady state: the speed the subject uses as its steady value tracks, slowly,
        the speed the puck actually required (a low-pass of the deadbeat speed, clipped to
        ``learn_target_range`` against wild plans; it removes the bias of the planning model), with
        the time constant ``steady_learn_tau_s`` in seconds. Eyes closed, the deadbeat speed comes
        from the predicted puck, a poorer teacher: the longer ``steady_learn_tau_novision_s`` (the
        steady speed learned with vision carries over, ``base_scale0``), so that the learned speed
        does not follow the cycle-to-cycle energy (which would add to the loop's gain). The
        learned scale stays within ``base_scale_range``."""
        if plan is None:
            return
        subj, prm = self.subj, self.prm
        tau_l = subj.steady_learn_tau_s if vis else subj.steady_learn_tau_novision_s
        rate = min(self.T / max(tau_l, 1e-6), 1.0)  # per impact, from a time constant in s
        target = min(max(V_d / self.ss.mu_dot, prm.learn_target_range[0]), prm.learn_target_range[1])
        self.base_scale += rate * (target - self.base_scale)
        self.base_scale = min(max(self.base_scale, prm.base_scale_range[0]), prm.base_scale_range[1])

    def _heard_flight_error(self, t_now, hit_side):
        """(dt* - flight) / dt* of the flight that ends at ``t_now`` when it was flown with the
        eyes closed from an impact and is within ``timing_flight_tol_frac`` of dt* (the flights the
        impact-timing loop counts), else 0."""
        if hit_side is None or self.last_t is None or not self.closed_last:
            return 0.0
        ft = t_now - self.last_t
        if abs(ft - self.T) >= self.prm.timing_flight_tol_frac * self.T:
            return 0.0
        return (self.T - ft) / self.T

    def _adapt_to_flight_times(self, t_now, hit_side, vis):
        """Impact-timing loop (auditory / haptic, thesis §8.4), on the flights flown with the eyes
        closed (with vision the deadbeat plan from the seen puck has the timing).

        The flight times heard are integrated into a speed offset in the direction of a stroke's
        immediate effect -- a flight that came short is answered by a faster arm, which sends the
        puck higher (a longer flight) -- scaled by |S_t| (rad/s per s, the internal model of the
        period-one orbits; integrating along S_t's own sign, the steady orbits' direction, would
        run away to the bound). The same errors open the arms (``aperture_adapt_gain``): short
        flights a steeper launch, long ones a flatter one, where a faster arm alone would send the
        puck higher up the arms on a flat path rather than make the flight longer. Flights off
        dt* by more than ``timing_flight_tol_frac`` are ignored; the offsets are bounded by
        ``timing_bias_limit`` and ``aperture_bias_limit_deg``.
        """
        subj, prm, T = self.subj, self.prm, self.T
        if hit_side is not None and self.last_t is not None and self.closed_last:
            ft = t_now - self.last_t
            if abs(ft - T) < prm.timing_flight_tol_frac * T:
                self.timing_bias += subj.timing_adapt_gain * abs(self.S_t) * (T - ft)
                lim_b = prm.timing_bias_limit * self.ss.mu_dot
                self.timing_bias = min(max(self.timing_bias, -lim_b), lim_b)
                self.aim_bias += subj.aperture_adapt_gain * self.k_aperture * (T - ft) / T
                lim_a = math.radians(prm.aperture_bias_limit_deg) * self.k_aperture
                self.aim_bias = min(max(self.aim_bias, -lim_a), lim_a)
        self.last_t = t_now if hit_side is not None else None
        self.closed_last = not vis

    def _energy_loop(self, E, E_hat, V_d, side, rhythm):
        """How fast: the energy loop, then motor noise (rad/s).

        The deadbeat speed computed for the *estimated* energy (dV/dE linearised from eq. 5.2) is
        applied with the fraction kappa = G / S around the learned steady speed (eq. 7.9), G < 0
        the subject's relative gain (lower without vision) and S < 0 the relative deadbeat
        sensitivity of the tempo (the subject's internal model), so that the gain is the
        subject's, not the tempo's. In the sensorless sustained mode the sustained part's speed is
        a weak proportional energy feedback from the noisy estimate (relative gain G around the
        learned steady speed, eq. 7.9) instead of the deadbeat plan for the predicted puck. Eyes
        closed, the correction around the learned steady speed saturates at
        ``speed_correction_limit_novision`` (relative): extreme plans from the predicted puck are
        not trusted. With ``energy_gain_error_scale_novision`` > 0 the eyes-closed fraction rises
        from kappa towards 1 with the estimated relative energy error
        (:func:`error_dependent_fraction`; off by default). With ``lever_arm_novision`` = λ > 0
        the eyes-closed steady speed is scaled by (s* / s_plan)^λ, s_plan the contact distance
        along the arm of the planned impact: λ = 1 keeps the arm's steady speed *at the contact*
        when the puck comes further up or down the arm; with ``lever_arm_deadzone_novision`` = d
        only the part of |ln(s_plan / s*)| beyond d counts (off by default; docs/model-measurements.md
        section 12). The estimate's error acts through dV/dE at the incoming speed u that a puck
        of energy E has at the steady impact point, at least ``energy_linearisation_min_speed_frac``
        × |v*| (0 by default: u itself, bounded at 1 mm/s; docs/model-measurements.md section 9).
        """
        subj, ss = self.subj, self.ss
        seen = self.vision or self.looking
        G = subj.gain_vision if seen else subj.gain_novision
        kappa = min(max(G / (self.S_kappa if self.vision or not seen else self.S_kappa_seen), 0.0), 1.0)
        if not seen:
            kappa = error_dependent_fraction(
                kappa,
                E_hat / ss.energy - 1.0,
                self.prm.energy_gain_error_scale_novision,
                self.prm.energy_gain_error_power,
            )
        base = ss.mu_dot * self.base_scale + self.timing_bias
        u_in = math.sqrt(max(2 * (E - self.g * ss.point(side)[1]), 1e-6))
        u_in = max(u_in, self.prm.energy_linearisation_min_speed_frac * ss.speed)
        V_d += -ss.e / ((1 + ss.e) * ss.s_contact * u_in) * (E_hat - E)
        if not seen and self.prm.lever_arm_novision > 0.0:
            x = math.log(max(self.s_plan, 0.05) / ss.s_contact)
            x = math.copysign(max(abs(x) - self.prm.lever_arm_deadzone_novision, 0.0), x)
            base *= math.exp(-self.prm.lever_arm_novision * x)
        V = base + kappa * (V_d - base)
        if rhythm:
            V_lin = base * (1 + G * (E_hat / ss.energy - 1))
            V += self.w * (V_lin - V)
        if not seen:
            lim_v = max(subj.speed_correction_limit_novision, 0.0) * base
            V = min(max(V, base - lim_v), base + lim_v)
        return V * (1 + (subj.motor_noise if seen else subj.motor_noise_novision) * self.rng.standard_normal())

    def _lapse(self, t_u, V):
        """Lapses (rate per impact ``lapse_rate_vision`` / ``lapse_rate_novision``): a mistimed
        stroke (timing error of either sign, uniform in ``lapse_mistime_s``), a weak stroke (speed
        times a factor uniform in ``lapse_weak_factor``) or a frozen arm (no stroke), drawn with the
        shares ``lapse_probabilities``. Returns (kind or '', t_u, V)."""
        subj, prm, rng = self.subj, self.prm, self.rng
        lapse = ""
        rate = subj.lapse_rate_vision if self.vision or self.looking else subj.lapse_rate_novision
        if rng.uniform() < rate:
            lapse = str(rng.choice(list(prm.lapse_kinds), p=list(prm.lapse_probabilities)))
            if lapse == "mistimed":
                t_u += rng.choice([-1, 1]) * rng.uniform(*prm.lapse_mistime_s)
            elif lapse == "weak":
                V *= rng.uniform(*prm.lapse_weak_factor)
        return lapse, t_u, V

    def _plan_stroke(self, side, t_now, t_u, mu_imp, V):
        ch = self.chain[side]
        D = self.D
        x_f = ch.final_position()
        t_last = ch.t[-1] if ch.t else -math.inf
        d = PUSH[side] * V * D / MJ_PEAK
        x0 = mu_imp - d / 2
        ts = t_u - D / 2
        prm = self.prm
        if abs(x_f - x0) > math.radians(prm.stroke_reposition_deg):
            # one movement from the current rest position if its duration is plausible
            d1 = 2 * (mu_imp - x_f)
            D1 = MJ_PEAK * abs(d1) / max(V, 1e-6)
            if (
                PUSH[side] * d1 > 0
                and prm.stroke_stretch_range[0] * D <= D1 <= prm.stroke_stretch_range[1] * D
                and t_u - D1 / 2 >= max(t_now, t_last)
            ):
                D, d, ts = D1, d1, t_u - D1 / 2
            else:
                tp_end = ts - prm.move_margin_s
                Dp = min(prm.prep_duration_s[1], tp_end - max(t_now + prm.move_margin_s, t_last))
                if Dp >= prm.prep_duration_s[0]:
                    ch.add_step(tp_end - Dp, Dp, x0 - x_f)
                else:
                    d1 = 2 * (mu_imp - x_f)
                    if PUSH[side] * d1 <= 0:
                        d1 = PUSH[side] * math.radians(prm.min_stroke_deg)
                    D = min(
                        max(MJ_PEAK * abs(d1) / max(V, 1e-6), prm.stroke_duration_bounds_s[0]),
                        prm.stroke_duration_bounds_s[1],
                    )
                    d = d1
                    ts = max(t_u - D / 2, t_now, t_last)
        ts = max(ts, t_last)
        ch.add_step(ts, D, d)
        # return to the ready position, avoiding the other arm's stroke if there is time
        tr = ts + D + self.subj.return_pause_s
        avail = (t_u + self.T - self.D / 2 - prm.return_margin_s) - tr
        Dr = self.subj.return_duration_s
        if avail >= prm.return_min_s:
            Dr = min(Dr, avail)
        ready = self.ready[side] + math.radians(prm.ready_noise_deg) * self.rng.standard_normal()
        ch.add_step(tr, Dr, ready - ch.final_position())

    def _plan_sine(self, side, other, t_now, t_u, mu_imp, V, bias=0.0):
        w, phi = self.omega, self.phi
        a = V / (w * math.cos(phi))
        # the new sinusoid takes over after the sensorimotor delay (not within
        # the impact's neighbourhood: the arm just hit keeps its old plan through
        # the impact, so its acceleration at impact is the planned one)
        # and the blend is over a margin before the coming impact (the 10-Hz
        # content of the arm around each impact is the sinusoid's)
        dt_u = max(t_u - t_now, 0.0)
        delay = min(self.subj.replan_delay_s, self.prm.replan_delay_max_frac * dt_u)
        t_from = t_now + delay
        width = max(t_u - delay - t_from, self.prm.blend_min_s)
        c = mu_imp - PUSH[side] * a * math.sin(phi)
        self.sine[side].add_plan(t_from, width, c, PUSH[side] * a, w, t_u, phi, **self.blend)
        # the learned aperture (``bias``, signed for ``side``) opens both arms:
        # the other arm's angle takes it with its own sign
        c_o = self.ss.arm_angle(other) - bias - PUSH[other] * a * math.sin(phi)
        # bimanual coupling: the other arm's centre follows the re-aim of the
        # coming impact's arm (same-sign shift of the angle: the parallel,
        # wiper-like motion of the sustained mode), by the fraction
        # ``aim_coupling`` (eyes closed ``aim_coupling_novision``); the
        # aperture part of the aim is not a parallel shift and is not passed on
        c_o += self.coupling * (mu_imp - bias - self.ss.arm_angle(side))
        self.sine[other].add_plan(t_from, width, c_o, PUSH[other] * a, w, t_u + self.T, phi, **self.blend)

    def rest(self, t_now):
        """Bring both arms to rest at their ready positions (after a drop)."""
        prm = self.prm
        self.t_last_event = None  # the time until the relaunch teaches nothing
        for s in ("left", "right"):
            if self.w < 1.0:
                ch = self.chain[s]
                t0 = max(t_now + prm.rest_delay_s, ch.end_time(), ch.t[-1] if ch.t else -math.inf)
                ch.add_step(t0, prm.rest_duration_s, self.ready[s] - ch.final_position())
            if self.w > 0.0:
                self.sine[s].add_plan(
                    t_now + prm.rest_sine_delay_s,
                    prm.rest_sine_duration_s,
                    self.ready[s],
                    0.0,
                    self.omega,
                    0.0,
                    0.0,
                    **self.blend,
                )


@dataclass(frozen=True)
class RecordingParams:
    """One recording's events around the planner: beeps, blinks and peeks, throws, drops and
    the event search; the ``[recording]`` table of ``synthetic/defaults.toml`` (each value is
    documented there with its unit). Build with :meth:`from_dict` (every key required,
    unknown keys rejected) or :meth:`defaults`."""

    first_beep_min_s: float
    blink_duration_s: tuple[float, float]
    peek_duration_factor: tuple[float, float]
    first_launch_s: tuple[float, float]
    launch_position_sd_m: float
    launch_angle_sd_deg: float
    launch_speed_sd_frac: float
    lost_slide_s: float
    relaunch_pause_factor: tuple[float, float]
    stall_impacts: int
    stall_interval_s: float
    dead_impacts: int
    dead_flight_frac: float
    eyes_open_until_steady_impacts: int
    eyes_open_steady_frac: float
    restitution_range: tuple[float, float]
    event_horizon_periods: float
    event_horizon_extra_s: float
    scan_dt_s: float
    scan_chunk_periods: float

    @classmethod
    def from_dict(cls, d: dict) -> RecordingParams:
        """From the ``[recording]`` table; a missing or unknown key is a ValueError."""
        return cls(**_table_kwargs(cls, d, "recording"))

    @classmethod
    def defaults(cls) -> RecordingParams:
        """The values of ``synthetic/defaults.toml``."""
        return cls.from_dict(load_defaults()["recording"])


class _LookingUntilSteady:
    """Eyes-closed block with ``recording.eyes_open_until_steady_impacts`` = K > 0: the eyes are
    open from the start and from each loss of the puck until K successive flights from the other
    arm end within ``eyes_open_steady_frac`` × dt* of it, and close at the K-th impact (the
    thesis's subjects closed their eyes during steady-state cycles, §8.2.2). The open phases are
    appended to the controller's ``eyes_open``, and the controller plans the seen flights as with
    vision (``Controller.looking``). Does nothing with K = 0 or with vision."""

    def __init__(self, ctl, rp, vision, duration_s):
        self.ctl, self.duration_s, self.T = ctl, duration_s, ctl.T
        self.K = 0 if vision else rp.eyes_open_until_steady_impacts
        self.tol = rp.eyes_open_steady_frac
        self.i_open, self.n_ok = None, 0
        self.lost(0.0)

    def lost(self, t):
        """The puck is lost at ``t`` (or the recording starts): the eyes open."""
        self.n_ok = 0
        if self.K > 0 and self.i_open is None:
            self.ctl.eyes_open.append((t, self.duration_s))
            self.i_open, self.ctl.looking = len(self.ctl.eyes_open) - 1, True

    def impact(self, t, flight, other_arm):
        """An impact at ``t`` ends a flight of ``flight`` seconds (from the other arm or not)."""
        if self.i_open is None:
            return
        ok = other_arm and abs(flight - self.T) < self.tol * self.T
        self.n_ok = self.n_ok + 1 if ok else 0
        if self.n_ok >= self.K:  # steady again: the eyes close at this impact
            self.ctl.eyes_open[self.i_open] = (self.ctl.eyes_open[self.i_open][0], t)
            self.i_open, self.ctl.looking = None, False


def simulate_recording(
    app: Apparatus,
    subj: SubjectParams,
    tempo_ms: float,
    vision: bool,
    duration_s: float,
    rng: np.random.Generator,
    restitution_sd: float = 0.04,
    beep_start_s: float | None = None,
    base_scale0: float | None = None,
    timing_bias0: float | None = None,
    params: ControllerParams | None = None,
    recording: RecordingParams | None = None,
    table0: tuple[float, float] | None = None,
) -> RecordingSim:
    """Simulate one recording (one half-block) of ``duration_s`` seconds.
    ``base_scale0``, ``timing_bias0``: the learned steady-speed scale and
    impact-timing offset carried over from the previous recording of the
    block (``sim.extra``), None for a fresh start. ``params``: the planner's
    fixed parts (default: ``[controller]`` of ``synthetic/defaults.toml``);
    ``recording``: the events around it (default: ``[recording]``).
    ``table0``: the subject's estimates (e, g_eff in m/s^2) of the table carried over from its
    previous recording of the session (``sim.extra["table"]``), None at the start of a session:
    the prior, the reference table's (:func:`reference_apparatus`)."""
    rp = RecordingParams.defaults() if recording is None else recording
    T = tempo_ms / 1000.0
    ref = reference_apparatus()
    prm = ControllerParams.defaults() if params is None else params
    r_plan = preferred_distance(task_r_star(subj.r_star_m, app, ref), T, vision, prm)
    if table0 is None:
        # the e the subject experienced in its familiarisation: the table's at this orbit's impacts
        e_x = orbit_restitution(app, steady_state(app, r_plan, T).speed) if prm.learn_experienced_restitution else None
        e0, g0 = familiarised_table(app, ref, prm, e_x)
    else:
        e0, g0 = float(table0[0]), float(table0[1])
    ss = steady_state(app, r_plan, T, e0, g0)
    w = subj.sustained_weight(tempo_ms, vision)
    if beep_start_s is None:
        beep_start_s = rng.uniform(rp.first_beep_min_s, rp.first_beep_min_s + T)
    beeps = np.arange(beep_start_s, duration_s, T)
    if vision:
        closed = _intervals(rng, duration_s, subj.blink_rate_hz, *rp.blink_duration_s)
        eyes_open = _complement(closed, duration_s)
    else:
        lo, hi = rp.peek_duration_factor
        eyes_open = _intervals(rng, duration_s, subj.peek_rate_hz, lo * subj.peek_duration_s, hi * subj.peek_duration_s)
    ctl = Controller(
        app,
        subj,
        ss,
        vision,
        w,
        beeps,
        eyes_open,
        rng,
        base_scale0=base_scale0,
        timing_bias0=timing_bias0,
        params=params,
        reference=ref,
    )
    sim = Wiper(app, scan_dt=rp.scan_dt_s, scan_chunk_s=rp.scan_chunk_periods * T)
    e_mean = app.restitution
    e_lo, e_hi = rp.restitution_range

    def e_draw():
        return float(np.clip(e_mean + restitution_sd * rng.standard_normal(), e_lo, e_hi))

    segments, impacts, events = [], [], []
    t = rng.uniform(*rp.first_launch_s)
    segments.append(Segment(0.0, t, None, None))
    pending_launch = True
    t_plan = None  # the planned time of the coming contact (s)
    n_fast = 0
    n_short = 0  # consecutive impacts each within dead_flight_frac x dt* of the previous event
    looking = _LookingUntilSteady(ctl, rp, vision, duration_s)
    while t < duration_s:
        if pending_launch:
            p = ctl.ss.point("left") + rng.normal(0, rp.launch_position_sd_m, 2)
            v = ctl.ss.out_velocity("left")
            ang = math.radians(rng.normal(0, rp.launch_angle_sd_deg))
            c, s_ = math.cos(ang), math.sin(ang)
            v = np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]]) * (1 + rng.normal(0, rp.launch_speed_sd_frac))
            omega = 0.0  # the puck's spin (rad/s; it changes only with [physics] arm_friction)
            events.append({"t": t, "kind": "launch", "side": "left"})
            t_plan = ctl.plan(t, p, v, "right", None)["t_pred"]
            pending_launch = False
            last_side = "left"
            n_short = 0
        t_max = min(t + rp.event_horizon_periods * T + rp.event_horizon_extra_s, duration_s)
        # the contact search looks first up to a tenth of a period past the planned contact
        ahead = t_plan - t + 0.1 * T if t_plan is not None and t_plan > t else None
        ev = sim.next_event(t, p, v, ctl.arms, t_max, e_draw, scan_first_s=ahead, omega0=omega)
        t_plan = None
        segments.append(Segment(t, ev.t, p, v))
        if ev.kind == "lost" and ev.reason == "stall" and ev.t >= duration_s:
            break
        if ev.kind == "impact":
            n_fast = n_fast + 1 if ev.t - t < rp.stall_interval_s else 0
            n_short = n_short + 1 if ev.t - t < rp.dead_flight_frac * T else 0
            looking.impact(ev.t, ev.t - t, ev.side != last_side)
            rec = {
                "t": ev.t,
                "kind": "impact",
                "side": ev.side,
                "p": ev.p,
                "v_minus": ev.v_minus,
                "v_plus": ev.v_plus,
                "mu": ev.mu,
                "mu_dot": ev.mu_dot,
                "mu_ddot": ev.mu_ddot,
                "s": ev.s_contact,
                "e": ev.restitution,
                "same_arm": ev.side == last_side,
            }
            impacts.append(rec)
            events.append(rec)
            last_side = ev.side
            t, p, v, omega = ev.t, ev.p, ev.v_plus, ev.omega_plus
            if n_fast >= rp.stall_impacts:
                ev.kind, ev.reason = "lost", "stall"
            elif 0 < rp.dead_impacts <= n_short:
                # a puck rattling low in the wedge, far below the orbit: the subject picks it up
                ev.kind, ev.reason = "lost", "dead"
            else:
                nxt = "left" if v[0] < 0 else "right"
                u_a, n_a = arm_frame(ev.mu, ev.side)
                sv = arm_point_velocity(p - app.radius * n_a, app.pivot(ev.side), ev.mu_dot)
                v_pred = newton_impact(ev.v_minus, n_a, sv, ctl.e_hat, ctl.e_t)
                # the table's mean e at this impact's approach speed (what the subject sees of e)
                e_seen = app.restitution_at(app.restitution, -float((ev.v_minus - sv) @ n_a))
                info = ctl.plan(t, p, v, nxt, ev.side, v_pred=v_pred, e_seen=e_seen)
                rec.update(info)
                t_plan = info["t_pred"]
                continue
        if ev.kind == "frame":
            events.append({"t": ev.t, "kind": "frame", "p": ev.p})
            t, p, v, omega = ev.t, ev.p, ev.v_plus, ev.omega_plus
            nxt = "left" if v[0] < 0 else "right"
            t_plan = ctl.plan(t, p, v, nxt, None)["t_pred"]
            continue
        # lost: the puck slides on for a moment, then is picked up (hidden)
        events.append({"t": ev.t, "kind": "lost", "reason": ev.reason})
        t_l = ev.t
        looking.lost(t_l)
        segments.append(Segment(t_l, min(t_l + rp.lost_slide_s, duration_s), ev.p, ev.v_minus))
        ctl.rest(t_l)
        t = t_l + subj.relaunch_pause_s * rng.uniform(*rp.relaunch_pause_factor)
        hidden = (t_l + rp.lost_slide_s, t)
        segments.append(Segment(hidden[0], hidden[1], None, None))
        pending_launch = True
    return RecordingSim(
        duration_s,
        tempo_ms,
        vision,
        w,
        mode_label(w),
        segments,
        impacts,
        events,
        ctl.arms,
        beeps,
        _union(ctl.eyes_open),
        ss,
        app,
        extra={"base_scale": ctl.base_scale, "timing_bias": ctl.timing_bias, "table": (ctl.e_hat, ctl.g_hat)},
    )
