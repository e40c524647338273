"""1-D bouncing ball on a sinusoidally vibrating racket (thesis §3.2,
eq. 3.4–3.17), built on the same flight and impact kernels as the Wiper
physics (:func:`juggle.synthetic.physics.flight`, :func:`newton_impact`). Used to
validate the kernels against the classical stability bounds (eq. 3.17).

The ball height is b(t) (up positive), the racket s(t) = A sin(w t)
(eq. 3.7); impacts are the roots of b(t) - s(t) = 0 found by a scan plus
Brent refinement on the analytic parabola.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .physics import flight, newton_impact


def stability_bounds(e: float, g: float, n: int = 1):
    """Bounds of A*w^2 for a stable period-one orbit (eq. 3.17), in m/s^2."""
    q = (1 - e) / (1 + e)
    lo = math.pi * n * q * g
    hi = g * math.sqrt((math.pi * n * q) ** 2 + 4 * (1 + e * e) ** 2 / (1 + e) ** 4)
    return lo, hi


def period_one(A: float, w: float, e: float, g: float, n: int = 1):
    """Fixed point of eq. 3.4–3.5: (phase phi*, impact position s*,
    post-impact velocity v*) from eq. 3.11–3.13 (decelerating branch,
    0 < phi* < pi/2). Raises ValueError when it does not exist."""
    c = (1 - e) / (1 + e) * n * math.pi * g / (A * w * w)
    if c > 1:
        raise ValueError("no period-one orbit: A w^2 below the lower bound of eq. 3.17")
    phi = math.acos(c)
    return phi, A * math.sin(phi), n * math.pi * g / w


class BouncingBall:
    """Simulator of the ball on the racket s(t) = A sin(w t)."""

    def __init__(self, A: float, w: float, e: float, g: float = 9.81):
        self.A, self.w, self.e, self.g = float(A), float(w), float(e), float(g)

    def racket(self, t):
        t = np.asarray(t, float)
        return self.A * np.sin(self.w * t), self.A * self.w * np.cos(self.w * t)

    def next_impact(self, t0: float, b0: float, v0: float, t_max: float | None = None):
        """Time, racket position and velocity of the first contact after t0,
        and the ball's velocity just before (None if none before t_max)."""
        if t_max is None:
            t_max = t0 + 4 * abs(v0) / self.g + 4 * math.pi / self.w + 1.0

        def f(t):
            # ball parabola (eq. 3.1) minus racket position (eq. 3.7)
            tau = t - t0
            return b0 + v0 * tau - 0.5 * self.g * tau * tau - self.A * np.sin(self.w * t)

        # scan: 200 points per racket period
        dt = 2 * math.pi / self.w / 200
        ts = np.arange(t0 + 1e-9, t_max, dt)
        d = f(ts)
        idx = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0]
        if idx.size == 0:
            return None
        i = idx[0]
        tc = brentq(f, ts[i], ts[i + 1], xtol=1e-13, rtol=4 * np.finfo(float).eps)
        return tc

    def step(self, t0: float, b0: float, v0: float):
        """One iteration of the Poincaré map (eq. 3.4–3.5) by exact simulation:
        from the post-impact state (t0, b0, v0) to the next one."""
        tc = self.next_impact(t0, b0, v0)
        if tc is None:
            return None
        # flight kernel (y-component carries the 1-D motion under gravity)
        (p,), (v,) = flight([0.0, b0], [0.0, v0], np.array([tc - t0]), self.g)
        s, sd = self.racket(tc)
        vp = newton_impact(np.array([v[1]]), np.array([1.0]), np.array([float(sd)]), self.e)
        return tc, float(s), float(vp[0])

    def simulate(self, t0: float, b0: float, v0: float, n_impacts: int):
        """Sequence of (t, s, v) post-impact states (n_impacts rows or fewer
        if the ball stops bouncing)."""
        out = []
        state = (t0, b0, v0)
        for _ in range(n_impacts):
            nxt = self.step(*state)
            if nxt is None:
                break
            out.append(nxt)
            state = nxt
        return np.array(out)
