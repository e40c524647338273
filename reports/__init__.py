"""Tables, figures and report.html from the derivatives and their statistics.

``build_report(deriv_dir, out_dir=None, *, stats=None, config=None, provenance=None) -> Path``
(the report.html path); the ``juggle report`` click command is
``juggle.reports.cli.report``. Modules: ``inputs`` (stats/*.csv, config.toml,
provenance.json), ``tables``/``figures``/``html``/``build``, ``thesis``
(published numbers), ``compare`` (ours beside them), ``chromium`` (headless
page check).
"""

from .build import build_report

__all__ = ["build_report"]
