"""`activerl report RUNS_DIR`: markdown tables and figures from run directories alone."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import tyro


@dataclasses.dataclass
class ReportArgs:
    """Tables (normalised scores, % fewer interactions, IQM) and figures from run directories."""

    runs_dir: tyro.conf.Positional[str]  # a directory holding run directories (searched recursively)
    out: str | None = None  # where report.md and the PNGs go (default: RUNS_DIR/report)
    evolution_epochs: tuple[int, ...] = (1, 4, 8, 16)  # epochs shown in the dataset-evolution figure
    # protocol variants drawn in that figure ("" = the presets); default: the presets where a task
    # has them, else every variant with both an active and a finetune run
    evolution_variants: tuple[str, ...] | None = None
    # glob patterns over task names (e.g. '*-medium-30'): each adds IQM tables over the tasks it
    # matches, beside those over each task family (which hold only the methods run on every task)
    iqm_tasks: tuple[str, ...] = ()
    # glob patterns over the tables' method labels (e.g. 'finetune+y25k' 'active+y25k-noterm'): the
    # learning-curve, bar and performance-profile figures draw only the rows they match; default: every row
    curve_labels: tuple[str, ...] = ()


def main(argv: list[str]) -> int:
    args = tyro.cli(ReportArgs, args=argv, prog="activerl report")
    from activerl.report.build import build_report

    try:
        path = build_report(Path(args.runs_dir), Path(args.out) if args.out else None, args.evolution_epochs,
                            args.evolution_variants, args.iqm_tasks, args.curve_labels)
    except (FileNotFoundError, ValueError) as e:
        print(f"activerl report: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0
