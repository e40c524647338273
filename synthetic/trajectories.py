"""Smooth arm-angle trajectories built by the controller, cycle by cycle.

Two primitive families (thesis §9.3, Fig. 9.2):

* :class:`StrokeChain` — the *discrete movement generator*: a superposition
  of minimum-jerk steps (Flash & Hogan), each starting and ending at rest, so
  any sum is C2-smooth. A stroke towards the puck is a step centred on the
  planned impact time (its bell-shaped velocity peaks at impact, so the
  acceleration at impact is ~0); the return to the ready position is another
  step.
* :class:`SineChain` — the *central pattern generator*: sinusoids
  mu(t) = c + a*sin(w (t - t_ref) + phi), one per half-cycle plan, joined by
  quintic smooth-step blends (C2).

Both evaluate a scalar time with ``eval(t)`` and an array with
``eval_array(t)``, returning (mu, mu_dot, mu_ddot) in rad, rad/s, rad/s^2.
:class:`MixedArm` is the weighted mixture used in the transition band.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

MAX_STEP_S = 2.0  # longest minimum-jerk step (s)


def _mj(tau):
    """Minimum-jerk normalised position, velocity, acceleration (per unit
    displacement and unit duration) for tau in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    pos = t3 * (10 - 15 * tau + 6 * t2)
    vel = 30 * t2 * (1 - tau) ** 2
    acc = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return pos, vel, acc


def _mj_pos(tau):
    """The position of :func:`_mj` alone (the same arithmetic, so the same bits)."""
    t2 = tau * tau
    t3 = t2 * tau
    return t3 * (10 - 15 * tau + 6 * t2)


def _phase_ramp(s, r):
    """Path of the oscillator blend: u(s) from 0 to 1 whose rate rises
    smoothly (quintic smooth-step) over the first r of the blend, stays
    constant, and falls over the last r -- peak rate 1 / (1 - r) instead of
    the quintic's 1.875, so a change of centre, amplitude or phase is spread
    evenly over the blend.
    Returns u, du/ds, d2u/ds2 (C2; s array or float in [0, 1])."""
    P = 1.0 / (1.0 - r)
    if np.ndim(s) == 0:  # scalar path (the event search calls it often): plain floats
        s = float(s)
        if s < r:
            x = s / r
            return (
                P * r * x**4 * (x * x - 3 * x + 2.5),
                P * x**3 * (10 - 15 * x + 6 * x * x),
                P * 30 * x * x * (1 - x) ** 2 / r,
            )
        if s > 1.0 - r:
            x = (1.0 - s) / r
            return (
                1.0 - P * r * x**4 * (x * x - 3 * x + 2.5),
                P * x**3 * (10 - 15 * x + 6 * x * x),
                -P * 30 * x * x * (1 - x) ** 2 / r,
            )
        return P * (0.5 * r + (s - r)), P, 0.0
    x0 = np.clip(np.asarray(s, float) / r, 0.0, 1.0)
    x1 = np.clip((1.0 - np.asarray(s, float)) / r, 0.0, 1.0)

    def S(x):  # quintic smooth-step and its derivative
        return x**3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2

    def S_int(x):  # integral of the smooth-step from 0 to x
        return x**6 - 3 * x**5 + 2.5 * x**4

    S0, dS0 = S(x0)
    S1, dS1 = S(x1)
    s_ = np.asarray(s, float)
    up, down = s_ < r, s_ > 1.0 - r
    g = np.where(up, P * S0, np.where(down, P * S1, P))
    dg = np.where(up, P * dS0 / r, np.where(down, -P * dS1 / r, 0.0))
    u = np.where(up, P * r * S_int(x0), np.where(down, 1.0 - P * r * S_int(x1), P * (0.5 * r + (s_ - r))))
    return u, g, dg


def _phase_ramp_u(s, r):
    """u(s) of :func:`_phase_ramp` alone for an array s (the same arithmetic)."""
    P = 1.0 / (1.0 - r)
    s_ = np.asarray(s, float)
    x0 = np.clip(s_ / r, 0.0, 1.0)
    x1 = np.clip((1.0 - s_) / r, 0.0, 1.0)

    def S_int(x):
        return x**6 - 3 * x**5 + 2.5 * x**4

    up, down = s_ < r, s_ > 1.0 - r
    return np.where(up, P * r * S_int(x0), np.where(down, 1.0 - P * r * S_int(x1), P * (0.5 * r + (s_ - r))))


class StrokeChain:
    """mu(t) = x0 + sum_j d_j * mj((t - t_j) / D_j); steps appended in order of
    start time, each no longer than MAX_STEP_S."""

    def __init__(self, x0: float):
        self.x0 = float(x0)
        self.t = []
        self.D = []
        self.d = []
        self.cum = [0.0]  # cum[j] = sum of d_0..d_{j-1}

    def add_step(self, t0: float, D: float, delta: float):
        if not (0 < D <= MAX_STEP_S):
            raise ValueError(f"step duration {D} outside (0, {MAX_STEP_S}]")
        if self.t and t0 < self.t[-1]:
            raise ValueError("steps must be appended in order of start time")
        self.t.append(float(t0))
        self.D.append(float(D))
        self.d.append(float(delta))
        self.cum.append(self.cum[-1] + float(delta))

    def final_position(self) -> float:
        return self.x0 + self.cum[-1]

    def end_time(self) -> float:
        return max((a + b for a, b in zip(self.t, self.D, strict=True)), default=-math.inf)

    def eval(self, t: float):
        hi = bisect.bisect_right(self.t, t)
        lo = bisect.bisect_left(self.t, t - MAX_STEP_S, 0, hi)
        m = self.x0 + self.cum[lo]
        md = mdd = 0.0
        for j in range(lo, hi):
            tau = (t - self.t[j]) / self.D[j]
            if tau >= 1.0:
                m += self.d[j]
            else:
                p, v, a = _mj(tau)
                m += self.d[j] * p
                md += self.d[j] * v / self.D[j]
                mdd += self.d[j] * a / self.D[j] ** 2
        return m, md, mdd

    def angle(self, t: float) -> float:
        """mu alone of :meth:`eval` (the same arithmetic; the contact search's root finding)."""
        hi = bisect.bisect_right(self.t, t)
        lo = bisect.bisect_left(self.t, t - MAX_STEP_S, 0, hi)
        m = self.x0 + self.cum[lo]
        for j in range(lo, hi):
            tau = (t - self.t[j]) / self.D[j]
            if tau >= 1.0:
                m += self.d[j]
            else:
                m += self.d[j] * _mj_pos(tau)
        return m

    def eval_array(self, t):
        t = np.asarray(t, float)
        m = np.full(t.shape, self.x0)
        md = np.zeros(t.shape)
        mdd = np.zeros(t.shape)
        if not self.t:
            return m, md, mdd
        order = None
        if t.ndim != 1 or (t.size > 1 and np.any(np.diff(t) < 0)):
            order = np.argsort(t.ravel())
            ts = t.ravel()[order]
        else:
            ts = t
        mm = np.full(ts.shape, self.x0)
        vv = np.zeros(ts.shape)
        aa = np.zeros(ts.shape)
        # only the steps that can overlap [ts[0], ts[-1]]; earlier ones are complete
        j_lo = bisect.bisect_left(self.t, ts[0] - MAX_STEP_S) if ts.size else 0
        j_hi = bisect.bisect_right(self.t, ts[-1]) if ts.size else 0
        mm += self.cum[j_lo]
        tj = np.asarray(self.t[j_lo:j_hi])
        Dj = np.asarray(self.D[j_lo:j_hi])
        dj = np.asarray(self.d[j_lo:j_hi])
        i0 = np.searchsorted(ts, tj, "left")
        i1 = np.searchsorted(ts, tj + Dj, "left")
        # completed steps: add d_j from i1 on (difference array)
        if dj.size:
            mm += np.cumsum(np.bincount(i1, weights=dj, minlength=ts.size + 1))[:-1]
        for j in np.nonzero(i1 > i0)[0]:
            sl = slice(i0[j], i1[j])
            tau = (ts[sl] - tj[j]) / Dj[j]
            p, v, a = _mj(tau)
            mm[sl] += dj[j] * p
            vv[sl] += dj[j] * v / Dj[j]
            aa[sl] += dj[j] * a / Dj[j] ** 2
        if order is None:
            return mm, vv, aa
        out = [np.empty(t.size) for _ in range(3)]
        for o, src in zip(out, (mm, vv, aa), strict=True):
            o[order] = src
        return tuple(o.reshape(t.shape) for o in out)

    def angle_array(self, t):
        """mu alone of :meth:`eval_array` for a 1-D array t in increasing order
        (the event search's scan): the same values, a third of the work."""
        ts = np.asarray(t, float)
        mm = np.full(ts.shape, self.x0)
        if not self.t or not ts.size:
            return mm
        j_lo = bisect.bisect_left(self.t, ts[0] - MAX_STEP_S)
        j_hi = bisect.bisect_right(self.t, ts[-1])
        mm += self.cum[j_lo]
        tj = np.asarray(self.t[j_lo:j_hi])
        Dj = np.asarray(self.D[j_lo:j_hi])
        dj = np.asarray(self.d[j_lo:j_hi])
        i0 = np.searchsorted(ts, tj, "left")
        i1 = np.searchsorted(ts, tj + Dj, "left")
        if dj.size:
            mm += np.cumsum(np.bincount(i1, weights=dj, minlength=ts.size + 1))[:-1]
        for j in np.nonzero(i1 > i0)[0]:
            sl = slice(i0[j], i1[j])
            mm[sl] += dj[j] * _mj_pos((ts[sl] - tj[j]) / Dj[j])
        return mm


def _smooth(s):
    """Quintic smooth-step and its first two derivatives (s in [0, 1])."""
    return _mj(s)


class SineChain:
    """Sequence of sinusoid plans mu_i(t) = c_i + a_i sin(w_i (t - r_i) + phi_i),
    plan i taking over from plan i-1 at T_i through a quintic blend of width
    W_i (requires T_{i+1} >= T_i + W_i). A plan with a = 0 is a rest.

    Two blends (``add_plan(..., blend=)``):

    * ``"position"``: mu = mu_{i-1} + s (mu_i - mu_{i-1}) -- a correction
      movement superimposed on the ongoing rhythm (the visually guided
      re-plan). Two sinusoids out of phase partly cancel mid-blend, and the
      arm can come to a near stop;
    * ``"oscillator"``: the oscillator's own state is modulated -- centre,
      amplitude and phase psi_i = phi_i - w r_i are each interpolated,
      mu = c(u) + a(u) sin(w t + psi(u)) (the amplitude and phase tuning of
      eq. 7.8, done continuously as a CPG does), u an even ramp
      (:func:`_phase_ramp`: the frequency is offset for the blend rather
      than pulsed); the phase takes the shorter way round. Needs the same w in both plans and amplitudes of
      one sign (else the position blend is used).

    Both are C2 and reach the new plan exactly at T_i + W_i."""

    def __init__(self, c0: float, ramp: float):
        if not 0.0 < ramp <= 0.5:
            raise ValueError(f"oscillator ramp share must be in (0, 0.5], got {ramp}")
        self.ramp = float(ramp)  # share of an oscillator blend over which its rate rises (and falls)
        self.T = [-math.inf]
        self.W = [0.0]
        self.P = [(float(c0), 0.0, 1.0, 0.0, 0.0)]
        self.K = ["position"]

    def add_plan(
        self,
        t_from: float,
        width: float,
        c: float,
        a: float,
        w: float,
        t_ref: float,
        phi: float,
        blend: str = "position",
    ):
        if blend not in ("position", "oscillator"):
            raise ValueError(f"blend must be 'position' or 'oscillator', got {blend!r}")
        t_from = max(float(t_from), self.T[-1] + self.W[-1])
        P = (float(c), float(a), float(w), float(t_ref), float(phi))
        if blend == "oscillator":
            P0 = self.P[-1]
            if P0[1] != 0.0 and P[1] != 0.0 and (abs(P0[2] - P[2]) > 1e-12 or P0[1] * P[1] < 0):
                blend = "position"
        self.T.append(t_from)
        self.W.append(max(float(width), 1e-3))
        self.P.append(P)
        self.K.append(blend)
        return t_from

    def _osc_params(self, i):
        """(c0, dc, a0, da, w, psi0, dpsi) of the oscillator blend of plan i
        (psi_i = phi_i - w r_i, the phase change taken the shorter way)."""
        c0, a0, w0, r0, f0 = self.P[i - 1]
        c1, a1, w1, r1, f1 = self.P[i]
        if a0 == 0.0 or a1 == 0.0:
            # from or to a rest: the amplitude grows or fades at the live phase
            w = w1 if a0 == 0.0 else w0
            psi = f1 - w1 * r1 if a0 == 0.0 else f0 - w0 * r0
            return c0, c1 - c0, a0, a1 - a0, w, psi, 0.0
        psi0 = f0 - w0 * r0
        dpsi = (f1 - w1 * r1 - psi0 + math.pi) % (2 * math.pi) - math.pi
        return c0, c1 - c0, a0, a1 - a0, w0, psi0, dpsi

    @staticmethod
    def _osc_blend(q, t, sin, cos, ramp):
        """mu = c(u) + a(u) sin(w t + psi(u)) and its first two time
        derivatives, u the even ramp ``ramp`` = (u, du/dt, d2u/dt2)."""
        c0, dc, a0, da, w, psi0, dpsi = q
        u, ut, utt = ramp
        A = a0 + u * da
        x = w * t + psi0 + u * dpsi
        xt = w + ut * dpsi
        sx, cx = sin(x), cos(x)
        m = c0 + u * dc + A * sx
        v = ut * dc + ut * da * sx + A * xt * cx
        acc = utt * dc + utt * da * sx + 2 * ut * da * xt * cx + A * utt * dpsi * cx - A * xt * xt * sx
        return m, v, acc

    @staticmethod
    def _f(P, t):
        c, a, w, r, phi = P
        x = w * (t - r) + phi
        s, co = np.sin(x), np.cos(x)
        return c + a * s, a * w * co, -a * w * w * s

    @staticmethod
    def _f1(P, t):
        c, a, w, r, phi = P
        x = w * (t - r) + phi
        s, co = math.sin(x), math.cos(x)
        return c + a * s, a * w * co, -a * w * w * s

    def eval(self, t: float):
        i = bisect.bisect_right(self.T, t) - 1
        i = max(i, 0)
        if i > 0 and t < self.T[i] + self.W[i]:
            W = self.W[i]
            s, sd, sdd = _smooth((t - self.T[i]) / W)
            sd /= W
            sdd /= W * W
            if self.K[i] == "oscillator":
                u, ud, udd = _phase_ramp((t - self.T[i]) / W, self.ramp)
                return self._osc_blend(self._osc_params(i), t, math.sin, math.cos, (u, ud / W, udd / (W * W)))
            m, v, a = self._f1(self.P[i], t)
            m0, v0, a0 = self._f1(self.P[i - 1], t)
            dm, dv, da = m - m0, v - v0, a - a0
            m = m0 + s * dm
            v = v0 + s * dv + sd * dm
            a = a0 + s * da + 2 * sd * dv + sdd * dm
            return m, v, a
        return self._f1(self.P[i], t)

    def angle(self, t: float) -> float:
        """mu alone of :meth:`eval` (the same arithmetic; the contact search's root finding)."""
        i = max(bisect.bisect_right(self.T, t) - 1, 0)
        c, a, w, r, phi = self.P[i]
        m = c + a * math.sin(w * (t - r) + phi)
        if i > 0 and t < self.T[i] + self.W[i]:
            W = self.W[i]
            if self.K[i] == "oscillator":
                u = _phase_ramp((t - self.T[i]) / W, self.ramp)[0]
                c0, dc, a0, da, w, psi0, dpsi = self._osc_params(i)
                return c0 + u * dc + (a0 + u * da) * math.sin(w * t + psi0 + u * dpsi)
            c0, a0, w0, r0, f0 = self.P[i - 1]
            m0 = c0 + a0 * math.sin(w0 * (t - r0) + f0)
            return m0 + _mj_pos((t - self.T[i]) / W) * (m - m0)
        return m

    def eval_array(self, t):
        t = np.asarray(t, float)
        shape = t.shape
        t = t.ravel()
        order = None
        if t.size > 1 and np.any(np.diff(t) < 0):
            order = np.argsort(t)
            t = t[order]
        m = np.empty(t.shape)
        v = np.empty(t.shape)
        a = np.empty(t.shape)
        if t.size == 0:
            return m.reshape(shape), v.reshape(shape), a.reshape(shape)
        first = max(bisect.bisect_right(self.T, t[0]) - 1, 0)
        last = max(bisect.bisect_right(self.T, t[-1]) - 1, 0)
        for i in range(first, last + 1):
            lo = 0 if i == first else int(np.searchsorted(t, self.T[i], "left"))
            hi = t.size if i == last else int(np.searchsorted(t, self.T[i + 1], "left"))
            if hi <= lo:
                continue
            ts = t[lo:hi]
            mi, vi, ai = self._f(self.P[i], ts)
            if i > 0:
                W = self.W[i]
                nb = int(np.searchsorted(ts, self.T[i] + W, "left"))
                if nb > 0 and self.K[i] == "oscillator":
                    tb = ts[:nb]
                    u, ud, udd = _phase_ramp((tb - self.T[i]) / W, self.ramp)
                    mi[:nb], vi[:nb], ai[:nb] = self._osc_blend(
                        self._osc_params(i), tb, np.sin, np.cos, (u, ud / W, udd / (W * W))
                    )
                elif nb > 0:
                    tb = ts[:nb]
                    m0, v0, a0 = self._f(self.P[i - 1], tb)
                    s, sd, sdd = _smooth((tb - self.T[i]) / W)
                    sd = sd / W
                    sdd = sdd / (W * W)
                    dm, dv, da = mi[:nb] - m0, vi[:nb] - v0, ai[:nb] - a0
                    mi[:nb] = m0 + s * dm
                    vi[:nb] = v0 + s * dv + sd * dm
                    ai[:nb] = a0 + s * da + 2 * sd * dv + sdd * dm
            m[lo:hi], v[lo:hi], a[lo:hi] = mi, vi, ai
        if order is not None:
            out = [np.empty(t.size) for _ in range(3)]
            for o, src in zip(out, (m, v, a), strict=True):
                o[order] = src
            m, v, a = out
        return m.reshape(shape), v.reshape(shape), a.reshape(shape)

    def angle_array(self, t):
        """mu alone of :meth:`eval_array` for a 1-D array t in increasing order
        (the event search's scan): the same values, less than half the work."""
        t = np.asarray(t, float)
        m = np.empty(t.shape)
        if t.size == 0:
            return m
        first = max(bisect.bisect_right(self.T, t[0]) - 1, 0)
        last = max(bisect.bisect_right(self.T, t[-1]) - 1, 0)
        for i in range(first, last + 1):
            lo = 0 if i == first else int(np.searchsorted(t, self.T[i], "left"))
            hi = t.size if i == last else int(np.searchsorted(t, self.T[i + 1], "left"))
            if hi <= lo:
                continue
            ts = t[lo:hi]
            c, a, w, r, phi = self.P[i]
            mi = c + a * np.sin(w * (ts - r) + phi)
            if i > 0:
                W = self.W[i]
                nb = int(np.searchsorted(ts, self.T[i] + W, "left"))
                if nb > 0 and self.K[i] == "oscillator":
                    tb = ts[:nb]
                    u = _phase_ramp_u((tb - self.T[i]) / W, self.ramp)
                    c0, dc, a0, da, w, psi0, dpsi = self._osc_params(i)
                    mi[:nb] = c0 + u * dc + (a0 + u * da) * np.sin(w * tb + psi0 + u * dpsi)
                elif nb > 0:
                    tb = ts[:nb]
                    c0, a0, w0, r0, f0 = self.P[i - 1]
                    m0 = c0 + a0 * np.sin(w0 * (tb - r0) + f0)
                    mi[:nb] = m0 + _mj_pos((tb - self.T[i]) / W) * (mi[:nb] - m0)
            m[lo:hi] = mi
        return m


class MixedArm:
    """w * sine + (1 - w) * stroke; with w = 0 or 1 only one family is used."""

    def __init__(self, stroke: StrokeChain, sine: SineChain, w: float):
        self.stroke, self.sine, self.w = stroke, sine, float(w)

    def eval(self, t):
        if self.w <= 0.0:
            return self.stroke.eval(t)
        if self.w >= 1.0:
            return self.sine.eval(t)
        a = self.stroke.eval(t)
        b = self.sine.eval(t)
        w = self.w
        return tuple((1 - w) * x + w * y for x, y in zip(a, b, strict=True))

    def angle(self, t: float) -> float:
        """mu alone of :meth:`eval` (the same arithmetic)."""
        if self.w <= 0.0:
            return self.stroke.angle(t)
        if self.w >= 1.0:
            return self.sine.angle(t)
        w = self.w
        return (1 - w) * self.stroke.angle(t) + w * self.sine.angle(t)

    def eval_array(self, t):
        if self.w <= 0.0:
            return self.stroke.eval_array(t)
        if self.w >= 1.0:
            return self.sine.eval_array(t)
        a = self.stroke.eval_array(t)
        b = self.sine.eval_array(t)
        w = self.w
        return tuple((1 - w) * x + w * y for x, y in zip(a, b, strict=True))

    def angle_array(self, t):
        """mu alone of :meth:`eval_array` for a 1-D array t in increasing order."""
        if self.w <= 0.0:
            return self.stroke.angle_array(t)
        if self.w >= 1.0:
            return self.sine.angle_array(t)
        w = self.w
        return (1 - w) * self.stroke.angle_array(t) + w * self.sine.angle_array(t)
