"""Study-level statistics (thesis §8.2.3, §8.3, Appendix C.3; SPEC §5-6).

Entry points: :func:`run_all_stats` (every tidy result table), the thesis
tables :func:`table_8_1` ... :func:`table_c_2`, :func:`to_markdown` and
:func:`describe`.  Each tidy table has the columns of :data:`TIDY_COLUMNS`;
``level`` is ``pooled_cycles`` (the thesis's analysis: cycles as
observations), ``subject_means`` or ``mixed_model``.
"""

from .database import condition_means, database_counts, exclusion_reasons, selected_cycles, subject_means
from .energy import energy_loop, energy_loop_points, homogeneity_of_slopes, normalise, normalised_energy_loop
from .modes import MODES, classify, modes_table
from .run import TABLE_NAMES, run_all_stats
from .tables import table_8_1, table_8_2, table_8_3, table_c_1, table_c_2, to_markdown, validation_long
from .tests_anova import f_ratio_test, factorial_anova_rows, mixed_model_rows, oneway_anova, rm_anova_rows, tukey_rows
from .tidy import DEFAULT_CONFIG, TIDY_COLUMNS, describe, format_p, make_config

__all__ = [
    "run_all_stats",
    "TABLE_NAMES",
    "table_8_1",
    "table_8_2",
    "table_8_3",
    "table_c_1",
    "table_c_2",
    "to_markdown",
    "describe",
    "format_p",
    "make_config",
    "DEFAULT_CONFIG",
    "TIDY_COLUMNS",
    "MODES",
    "classify",
    "modes_table",
    "normalise",
    "normalised_energy_loop",
    "energy_loop",
    "energy_loop_points",
    "homogeneity_of_slopes",
    "condition_means",
    "database_counts",
    "exclusion_reasons",
    "selected_cycles",
    "subject_means",
    "f_ratio_test",
    "factorial_anova_rows",
    "mixed_model_rows",
    "oneway_anova",
    "rm_anova_rows",
    "tukey_rows",
]
