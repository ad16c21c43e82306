"""The evaluation harness (paper Sec. V-B): every policy on the same seeded starts, streamed results,
summary tables and figures. See :func:`evaluate`, :func:`summarize`, :func:`make_figures`, and
:func:`paired_comparison` for two policies start by start."""

from frontier4d.evaluation.compare import PairedComparison, paired_comparison
from frontier4d.evaluation.figures import make_figures
from frontier4d.evaluation.harness import evaluate
from frontier4d.evaluation.jobs import Backend, Job, build_jobs
from frontier4d.evaluation.records import COLUMNS, EvaluationError, read_episodes
from frontier4d.evaluation.seeding import TrialSeeds, map_hash, trial_seeds
from frontier4d.evaluation.summary import SUMMARY_COLUMNS, SummaryRow, summarize, summarize_rows
from frontier4d.evaluation.workers import run_episode

__all__ = [
    "COLUMNS",
    "SUMMARY_COLUMNS",
    "Backend",
    "EvaluationError",
    "Job",
    "PairedComparison",
    "SummaryRow",
    "TrialSeeds",
    "build_jobs",
    "evaluate",
    "make_figures",
    "map_hash",
    "paired_comparison",
    "read_episodes",
    "run_episode",
    "summarize",
    "summarize_rows",
    "trial_seeds",
]
