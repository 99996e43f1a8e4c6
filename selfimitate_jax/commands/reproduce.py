"""Reproduce a figure or table of the paper (or one of ours) under results/.

Each target is a module of selfimitate_jax.reproductions; `selfimitate reproduce --list` lists them.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from pathlib import Path

from selfimitate_jax.errors import InputError

NAME = "reproduce"
HELP = "reproduce a paper figure/table (fig10, table3, fig8, fig11, ...) under results/"


def targets() -> dict[str, object]:
    import selfimitate_jax.reproductions as pkg

    names = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))
    mods = [importlib.import_module(f"{pkg.__name__}.{n}") for n in names]
    return {m.NAME: m for m in mods}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("target", nargs="?", help="what to reproduce (see --list)")
    p.add_argument("--list", action="store_true", help="list the targets and exit")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for the outputs (default: the checkout's results/; ./results for an "
                        "installed package)")
    p.add_argument("--quick", action="store_true",
                   help="a smaller run of the same target, for smoke tests (not the committed result)")


def run(args: argparse.Namespace) -> int:
    found = targets()
    if args.list or not args.target:
        import sys

        stream = sys.stdout if args.list else sys.stderr  # without a target: the list says what to name
        if not args.list:
            print("selfimitate reproduce: error: name a target, one of:", file=stream)
        width = max(len(name) for name in found)
        for name, mod in found.items():
            print(f"{name:{width}s}  {mod.HELP}", file=stream)
        return 0 if args.list else 2
    if args.target not in found:
        raise InputError(f"unknown target {args.target!r}; valid: {', '.join(found)}")
    if args.out is None:
        from selfimitate_jax.runtime import default_results_dir

        args.out = default_results_dir()
    args.out.mkdir(parents=True, exist_ok=True)
    for path in found[args.target].run(args):
        print(f"wrote {path}")
    return 0
