"""The Chapter 8 pipeline's steps, in order; one module per step.

=============== ============================ ==========================================================
step            unit (``DERIV/cache/...``)   what it makes
=============== ============================ ==========================================================
``session``     ``session/<sub>_<ses>``      the session context (lab→table transform, apparatus, markers)
``calibration`` ``calibration/<stem>``       gains A and hold matrix M, calibration.csv rows, Fig. C.4 data
``validation``  ``validation/<stem>``        a Table C.2 row, Fig. C.5 head angles
``recording``   ``recording/<stem>``         impacts.parquet, cycles.parquet of one juggling block
``database``    ``database/study``           cycles.parquet, impacts.parquet, recordings.csv, calibration.csv,
                                             gaze_validation.csv
``examples``    ``examples/study``           examples/fig_8_2_{slow,fast}.parquet, fig_c_4, fig_c_5
``stats``       ``stats/study``              stats/*.csv (juggle_analysis.stats.run_all_stats)
``report``      ``report/study``             tables/, figures/, report.html (juggle.reports.build_report)
=============== ============================ ==========================================================

Each step module declares ``NAME``, ``CONFIG_KEYS`` (only these enter its cache
key), ``CODE`` (the modules whose sources version it), ``tasks(index, earlier)``
(its tasks for a study) and ``run(spec, upstream)``; see :mod:`._common`. Adding
a step is one module here and its place in :data:`STEPS`.
"""

from . import calibration, database, examples, recording, report, session, stats, validation

#: the pipeline: steps in dependency order (a step's tasks may depend on the tasks of the steps before it)
STEPS = (session, calibration, validation, recording, database, examples, stats, report)

#: step name → the configuration keys it uses
STEP_KEYS = {s.NAME: tuple(s.CONFIG_KEYS) for s in STEPS}
#: step names in order
STEP_ORDER = [s.NAME for s in STEPS]
