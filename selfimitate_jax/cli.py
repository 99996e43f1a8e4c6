"""The ``selfimitate`` command line.

Each sub-command is a module in :mod:`selfimitate_jax.commands` that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Bad input raises :class:`InputError`, printed as one
line with exit status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from selfimitate_jax import __version__
from selfimitate_jax.errors import InputError


# Commands that run MJX (their output should not carry MJX's optional-backend notice).
_SIMULATING = {"simulate", "sweep", "reproduce", "imitate"}


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default prints the whole usage first)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def _command_modules():
    import selfimitate_jax.commands as pkg

    names = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_"))
    return [importlib.import_module(f"{pkg.__name__}.{name}") for name in names]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="selfimitate",
        description="Online action segmentation (Inc-KSFA) and incremental imitation learning "
        "(TGAR-HMM) of a simulated DARwIn-OP humanoid, as batched JAX programs.",
    )
    parser.add_argument("--version", action="version", version=f"selfimitate-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    from selfimitate_jax.runtime import enable_compilation_cache, import_mjx_quietly

    enable_compilation_cache()
    if args.command in _SIMULATING:
        from selfimitate_jax.sim._gl import choose_gl_backend

        choose_gl_backend()  # before mujoco's first import: it reads MUJOCO_GL only then
        import_mjx_quietly()
    try:
        return int(args._run(args) or 0)
    except InputError as err:
        print(f"selfimitate {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"selfimitate {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        if not _stdout_closed():
            raise  # another pipe (an encoder's, say) broke: not the reader of our output
        return 141  # the reader of our output left (`| head`): as a shell's SIGPIPE, no traceback


def _stdout_closed() -> bool:
    """Whether standard output's reader has gone (a pipe whose read end is closed polls as an error); if so
    it is pointed at the null device, so that the interpreter's last flush does not fail again."""
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        gone = any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no real file behind stdout (captured, replaced)
        return False
    if gone:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
    return gone


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
