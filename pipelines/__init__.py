"""The pipeline: stages, cache, executors, configuration and the ``juggle`` command line.

Modules
-------
``runner``   generic task runner: plan (cached vs to compute, with the reason), run, publish
             into DERIV, failure capture, resume, progress.
``cache``    the content-hash cache under ``DERIV/cache``: input-file hashes, code versions,
             cache keys, cache entries (manifest written last, through the atomic writer).
``executors`` serial / local process pool / Dask executors with identical outputs.
``steps``    the Chapter 8 steps, one module each (session, calibration, validation, recording,
             database, examples, stats, report): config keys, code, tasks, run function.
``pipeline`` the steps' tasks for a study (``build_pipeline``), run (``run_pipeline``).
``config``   the TOML configuration (``chapter8.toml`` is the default), validated key by key.
``validate`` ``juggle validate``: derivatives against ``STUDY/truth`` with the issue-4/5 tolerances.
``demo``     ``juggle demo``: synth → run → report → validate.
``cli``      the ``juggle`` click group (entry point ``juggle.pipelines.cli:main``).

Python use::

    from juggle.pipelines.config import load_config
    from juggle.pipelines.pipeline import build_pipeline, run_pipeline
    pipe = build_pipeline("STUDY", "DERIV", load_config())       # or load_config("my.toml")
    summary = run_pipeline(pipe, jobs=4)                          # or scheduler="tcp://host:8786"
"""
