"""Synthetic human-model generator of juggling studies (SPEC §9).

A model of a person doing the task — physics, a controller, sensors — whose
outputs show the Chapter 8 findings because of its mechanisms:

* :mod:`juggle.synthetic.physics` — exact, event-driven Wiper physics (eq. 5.1, 5.2):
  :class:`~juggle.synthetic.physics.Apparatus`, :class:`~juggle.synthetic.physics.Wiper`
  (``next_event``), kernels ``flight``, ``newton_impact``;
  :mod:`juggle.synthetic.bouncing_ball` — the 1-D bouncing ball (eq. 3.4–3.17).
  :mod:`juggle.synthetic.sensorless` — the wedge under open-loop sinusoidal actuation (§6.5).
* :mod:`juggle.synthetic.trajectories` — minimum-jerk stroke chains (discrete
  generator) and blended sinusoids (CPG), §9.3 Fig. 9.2.
* :mod:`juggle.synthetic.controller` — ``steady_state``, the subject's
  ``Controller`` (energy loop, aiming, timing, metronome, modes, lapses) and
  ``simulate_recording``.
* :mod:`juggle.synthetic.subject` — ``SubjectParams`` and ``draw_population``.
* :mod:`juggle.synthetic.sensors` — Optotrak lab frame, noise, drop-outs.
* :mod:`juggle.synthetic.headeye` (gaze helper) / :mod:`juggle.synthetic.headeye_simple`.
* :mod:`juggle.synthetic.truth` — true impacts and SPEC §4.7 cycles;
  :mod:`juggle.synthetic.summary` — Chapter 8 tables on the truth.
* :mod:`juggle.synthetic.study` — ``write_study(path, config, seed, jobs=None)``;
  :mod:`juggle.synthetic.config` — ``load_config`` (defaults.toml + TOML + flags);
  :mod:`juggle.synthetic.cli` — the click command ``synth`` (``juggle synth``).
"""

from .study import write_study  # noqa: F401
