"""Evaluation harness: parallel seeded episodes, paper-style tables with provenance, figures.

- :mod:`.evaluate`: :class:`EvalConfig`, :func:`evaluate`, :func:`run_episode_job`, :func:`run_jobs`;
- :mod:`.tables`: Table I style "mean ± std" Markdown/CSV and :func:`write_provenance`;
- :mod:`.figures`: per-method trajectory panels and bar charts (OpenCV, headless);
- :mod:`.formation_defs`: the formation-definition experiment (Fig. 7).
"""

from gym_uav_formation.harness.evaluate import EvalConfig, Job, evaluate, run_episode_job, run_jobs, validate_config
from gym_uav_formation.harness.tables import TABLE_I_COLUMNS, summarize, table_rows, write_provenance, write_table

__all__ = ["EvalConfig", "Job", "evaluate", "run_episode_job", "run_jobs", "validate_config", "TABLE_I_COLUMNS",
           "summarize", "table_rows", "write_provenance", "write_table"]
