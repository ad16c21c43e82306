"""``frontier4d evaluate-report DIR``: rewrite the summary and figures of an existing evaluation (and the
summary table and error report every ``evaluate`` ends with)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from frontier4d.cli import path_arg
from frontier4d.errors import Frontier4DWarning
from frontier4d.evaluation import make_figures, summarize
from frontier4d.evaluation.figures import recorded_goal
from frontier4d.evaluation.records import EPISODES_CSV, EvaluationError, read_episodes
from frontier4d.evaluation.summary import summary_markdown


def report(out: Path, no_figures: bool) -> None:
    """Summary table on stdout, figures; then the episodes that raised: a warning naming the first, or
    an error (exit 1) when every episode did, since the table then only counts failures."""

    if not no_figures:
        recorded_goal(out)  # an unreadable run.json fails before summary.csv is rewritten
    summary = summarize(out)
    print(summary_markdown(summary), end="")
    if not no_figures:
        for f in make_figures(out):
            print(f"figure: {f}", file=sys.stderr)
    n_error, n = sum(r.n_error for r in summary), sum(r.n for r in summary)
    if n_error:  # the summary counts them; the rows name the first
        e = next(r for r in read_episodes(out / EPISODES_CSV) if r["error"])
        what = (
            f"{n_error} of {n} episodes ended in an error, e.g. {e['map']} / {e['policy']} / "
            f"trial {e['trial']}: {e['error']} (the error column of {out / EPISODES_CSV})"
        )
        if n_error == n:
            raise EvaluationError(what)
        warnings.warn(what, Frontier4DWarning, stacklevel=2)


def _run_report(args: argparse.Namespace) -> int:
    report(args.out, args.no_figures)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("evaluate-report", help="rewrite summary.csv/.md and figures of an evaluation folder")
    r.add_argument("out", type=path_arg, metavar="DIR", help="an evaluation folder (holding episodes.csv)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.set_defaults(func=_run_report)
