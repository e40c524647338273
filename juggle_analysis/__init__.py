"""juggle-analysis: the bimanual impact-juggling experiment, from raw recordings to tables and figures.

Stages (subpackages/modules): ``io`` (lab file formats), ``frames``, ``signals``,
``gaze``, ``impacts``, ``cycles``, ``metrics``, ``selection``, ``stats``.
The analysis never imports ``synthetic``: it must not be able to see the truth.
"""

__version__ = "0.1.0"
