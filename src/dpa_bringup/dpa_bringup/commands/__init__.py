"""The `dpa` command's sub-commands: each module registers its own parsers (`register`), and
each command's function turns its flags into one typed library call and returns the exit
code (0 done, 1 failed, 2 refused). They import what they run when they run, so `dpa --help`
stays quick."""

from __future__ import annotations

import argparse
import os
import sys
import time

# In the order `dpa --help` lists them.
MODULES = ("run", "graph", "train", "sweep", "results", "watch", "detect_eval", "bench")


def default_out(prefix: str) -> str:
    return os.path.join("runs", time.strftime(f"{prefix}-%Y%m%d-%H%M%S"))


def error(command: str, err: object, code: int = 2) -> int:
    print(f"dpa {command}: {err}", file=sys.stderr)
    return code


Subparsers = argparse._SubParsersAction  # what `add_subparsers` returns
