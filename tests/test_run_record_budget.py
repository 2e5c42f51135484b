"""benchmarks/runs/ stays clonable as task families are added: the committed files under it hold at
most RUNS_BUDGET_BYTES in all, and no run directory more than RUN_BUDGET_BYTES (what a committed
run holds is listed in activerl/experiment/run_dir.py). Imports nothing of activerl, so it runs in
a fraction of a second."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

RUNS = Path(__file__).parents[1] / "benchmarks" / "runs"
RUNS_BUDGET_BYTES = 40_000_000  # all of benchmarks/runs/, for every task family to come
RUN_BUDGET_BYTES = 100_000  # one run directory (config.json, metrics.jsonl, machine.jsonl, summary.npz)


def committed_files(root: Path) -> list[Path]:
    """The files under `root` that a commit holds: tracked, or new and not git-ignored (so local
    runs' collected/ and checkpoint/ do not count). Outside a git checkout, every file."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                                cwd=root, capture_output=True, check=True).stdout.decode()
    except (OSError, subprocess.CalledProcessError):  # no git, or not a checkout
        return [Path(d) / name for d, _, names in os.walk(root) for name in names]
    return [root / name for name in listed.split("\0") if name and (root / name).is_file()]


def run_directory_sizes(root: Path, files: list[Path]) -> dict[Path, int]:
    """Bytes per run directory: a file counts towards the nearest directory above it holding a
    config.json (an experiment run), else towards its own directory (a benchmark record, a report)."""
    runs = {f.parent for f in files if f.name == "config.json"}
    sizes: dict[Path, int] = {}
    for f in files:
        owner = next((d for d in (f.parent, *f.parent.parents) if d in runs), f.parent)
        sizes[owner] = sizes.get(owner, 0) + f.stat().st_size
    return sizes


def over_budget(root: Path) -> tuple[int, list[str]]:
    """(total bytes, one line per run directory over RUN_BUDGET_BYTES)."""
    files = committed_files(root)
    sizes = run_directory_sizes(root, files)
    lines = [f"{d.relative_to(root)}: {n:,} bytes" for d, n in sorted(sizes.items()) if n > RUN_BUDGET_BYTES]
    return sum(sizes.values()), lines


def test_benchmark_runs_fit_their_budgets():
    total, too_big = over_budget(RUNS)
    assert total <= RUNS_BUDGET_BYTES, (f"{RUNS} holds {total:,} committed bytes; the budget is "
                                        f"{RUNS_BUDGET_BYTES:,} for every task family")
    assert not too_big, (f"run directories over {RUN_BUDGET_BYTES:,} bytes (commit config.json, "
                         "metrics.jsonl, machine.jsonl and summary.npz only):\n" + "\n".join(too_big))


def test_the_budget_check_names_a_run_directory_over_it(tmp_path):
    small = tmp_path / "maze2d" / "t" / "td3bc-active" / "seed0"
    big = tmp_path / "maze2d" / "t" / "td3bc-finetune" / "seed0"
    for run in (small, big):
        (run / "nested").mkdir(parents=True)
        (run / "config.json").write_text("{}")
    (small / "summary.npz").write_bytes(b"x" * (RUN_BUDGET_BYTES - 100))
    # a file in a subdirectory counts towards its run
    (big / "nested" / "epoch_001.json").write_bytes(b"x" * RUN_BUDGET_BYTES)
    total, too_big = over_budget(tmp_path)
    assert total == 2 * 2 + (RUN_BUDGET_BYTES - 100) + RUN_BUDGET_BYTES
    assert too_big == [f"{big.relative_to(tmp_path)}: {RUN_BUDGET_BYTES + 2:,} bytes"]
