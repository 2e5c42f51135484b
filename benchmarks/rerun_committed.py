"""Rerun a committed run from its `config.json` and compare its metrics, line by line, with the
committed `metrics.jsonl` (every field but the wall-clock ones must be equal to the bit).

    XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" taskset -c 0 \\
        python benchmarks/rerun_committed.py \\
        benchmarks/runs/locomotion/hopper-random-30/td3bc-active+ln/seed0 --runs-dir /tmp/rerun

The rerun goes to `--runs-dir` (resumable: run it again to continue), trains its own offline
phase and generates its dataset if `ACTIVERL_DATA_DIR` lacks it. A seed reproduces bit for bit
only on the CPU kind, XLA flags and usable-core count the committed run recorded (its
`machine.jsonl`; docs/findings.md, "Core count and CPU kind"); the script prints both. `--compare`
only compares what the rerun has written so far.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from activerl.experiment.run_dir import without_wall_clock


def comparable(path: Path) -> list[dict]:
    lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return without_wall_clock(lines)


def compare(committed: Path, rerun: Path) -> bool:
    """Print one verdict per epoch; True when every epoch written so far is identical."""
    a, b = comparable(committed / "metrics.jsonl"), comparable(rerun / "metrics.jsonl")
    ok = True
    for old, new in zip(a, b, strict=False):  # the rerun may be partial
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        ok &= not diff
        print(f"epoch {old['epoch']}: " + ("identical" if not diff else f"differs in {', '.join(diff)}"))
    print(f"{len(b)} of {len(a)} committed lines compared: {'all identical' if ok else 'NOT identical'}")
    return ok


def machine(run: Path) -> str:
    path = run / "machine.jsonl"
    if not path.exists():
        return "not recorded"
    m = json.loads(path.read_text().splitlines()[0])["machine"]
    return f"{m.get('cpu')}, {m.get('cpus_usable', '?')} usable core(s), XLA_FLAGS={m.get('xla_flags')!r}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a committed run directory (holding config.json, metrics.jsonl)")
    p.add_argument("--runs-dir", type=Path, required=True, help="where the rerun goes")
    p.add_argument("--compare", action="store_true", help="only compare what the rerun has written")
    args = p.parse_args()

    from activerl.experiment.config import ExperimentConfig
    from activerl.experiment.run_dir import run_path_for

    config_path = args.run / "config.json"
    cfg = ExperimentConfig.from_dict(json.loads(config_path.read_text()), source=str(config_path))
    rerun = run_path_for(args.runs_dir, cfg)
    if not args.compare:
        from activerl.experiment.loop import run_experiment
        from activerl.machine import machine_record

        here = machine_record()
        print(f"committed run: {machine(args.run)}")
        print(f"this machine:  {here.get('cpu')}, {here.get('cpus_usable', '?')} usable core(s), "
              f"XLA_FLAGS={here.get('xla_flags')!r}")
        run_experiment(cfg, args.runs_dir, resume=True)
    return 0 if compare(args.run, rerun) else 1


if __name__ == "__main__":
    sys.exit(main())
