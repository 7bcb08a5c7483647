"""Command-line subcommands of the experiments layer: ``study`` (and ``sweep``)."""

from __future__ import annotations

import argparse
import os
import sys

from snakeshape.errors import SnakeshapeError


def _cmd_study(args: argparse.Namespace) -> int:
    from snakeshape.experiments.study import run_study, summary_table
    from snakeshape.io import prepare_out

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if args.trials <= 0:
        raise SnakeshapeError(f"--trials must be a positive integer, got {args.trials}")
    if args.workers <= 0:
        raise SnakeshapeError(f"--workers must be a positive integer, got {args.workers}")
    out = prepare_out(args.out)
    try:
        summary = run_study(args.scenario, args.trials, args.seed, args.workers, out, methods,
                            progress=not args.quiet)  # fmt: skip
    except KeyboardInterrupt:
        print(f"snakeshape study: interrupted; finished trials are kept in {out}/trials "
              "(run the same command again to continue)", file=sys.stderr)  # fmt: skip
        return 130
    print(summary_table(summary))
    print(f"-> {out}/summary.json, summary.md, study.png")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the experiments' subcommands to the ``snakeshape`` parser."""
    st = sub.add_parser("study", help="success-rate study over seeded step fields")
    st.add_argument("scenario", help="a field scenario (e.g. step-field)")
    st.add_argument("--trials", type=int, required=True, help="number of fields (seeds)")
    st.add_argument("--seed", type=int, default=0, help="first seed")
    st.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes")
    st.add_argument("--methods", default="shape-shift,paper,auto", help="comma-separated")
    st.add_argument("--out", required=True, help="output folder (resumes if it holds trials)")
    st.add_argument("--quiet", action="store_true", help="no progress bar")
    st.set_defaults(func=_cmd_study)
