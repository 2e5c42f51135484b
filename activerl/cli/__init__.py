"""`activerl` console script: dispatch to one module per command group.

Each command module exposes `main(argv: list[str]) -> int` and builds its own parser from
dataclasses with tyro, so a command's flags live next to the code that uses them.
"""

from __future__ import annotations

import importlib
import os
import sys

# Threaded BLAS makes the tiny per-step matmuls of policy inference ~50x slower; set before
# numpy is first imported by any command.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# What a user's input or files cause (the messages name the field, value or file at fault); set
# ACTIVERL_TRACEBACK=1 to see the traceback instead.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError)

COMMANDS = {
    "data": ("activerl.cli.data", "generate, list and show offline datasets"),
    "run": ("activerl.cli.run", "run an experiment (offline phase + active epochs)"),
    "sweep": ("activerl.cli.sweep", "run a grid of experiments (TOML) on a local Ray or a Ray cluster"),
    "report": ("activerl.cli.report", "tables and figures from run directories"),
    "behavior": ("activerl.cli.behavior", "train and export the behaviour policies (SAC)"),
    "demo": ("activerl.cli.demo", "a small finetune-vs-active comparison on maze2d-medium-easy"),
}


def _usage() -> str:
    lines = ["usage: activerl COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<8} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "`activerl COMMAND --help` lists a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"activerl: unknown command {name!r}; known: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except USER_ERRORS as e:  # bad input, a missing or corrupt file: one line, not a traceback
        if os.environ.get("ACTIVERL_TRACEBACK"):
            raise
        print(f"activerl {name}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
