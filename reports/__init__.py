"""Tables, figures and report.html from the derivatives (SPEC §6).

``build_report(deriv_dir, out_dir=None) -> Path`` (the report.html path);
the ``juggle report`` click command is ``juggle.reports.cli.report``.
Modules: ``tables``/``figures``/``html``/``build``, ``thesis`` (published
numbers), ``compare`` (ours beside them), ``chromium`` (headless page check),
``fabricate`` (a fabricated DERIV for tests and the benchmark).
"""

from .build import build_report

__all__ = ["build_report"]
