"""juggle-analysis: the bimanual impact-juggling experiment, from raw recordings to tables and figures.

Modules: ``io`` (lab file formats), ``frames``, ``signals``, ``gaze``, ``impacts``,
``cycles``, ``metrics``, ``selection``, ``recording`` (one recording), ``session``
(what serves a session's recordings), ``config`` (every analysis setting),
``stats`` (the study statistics). The analysis never imports ``synthetic``: it
must not be able to see the truth.

The notebook facade gives exactly ``juggle run``'s rows::

    import juggle_analysis as ja
    study = ja.scan_study("STUDY")
    session = ja.load_session(study, subject="01", session="1")   # table frame, gaze calibrations, anthropometry
    rec = study.find(subject="01", session="1", task="juggle")[0]
    impacts, cycles = ja.analyze_recording(rec, session)
    cfg = ja.load_config("my.toml")                                # AnalysisConfig; load_session(..., config=cfg)
"""

__version__ = "0.1.0"

from .config import AnalysisConfig, ConfigError, load_config
from .io import Recording, RecordingFormatError, Study, scan_study
from .session import Session, analyze_recording, load_session

__all__ = [
    "AnalysisConfig",
    "ConfigError",
    "Recording",
    "RecordingFormatError",
    "Session",
    "Study",
    "__version__",
    "analyze_recording",
    "load_config",
    "load_session",
    "scan_study",
]
