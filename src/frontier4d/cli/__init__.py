"""frontier4d: learned frontier-based robot exploration (simulate, evaluate, train, benchmark).

The ``frontier4d`` command line.
Each command is one module (``frontier4d.cli.<name>``, listed in :data:`COMMANDS`) with a
``register(subparsers)`` function; every registered subcommand sets ``func`` to a callable taking the
parsed ``argparse.Namespace`` and returning an exit code. Errors derived from
:class:`frontier4d.errors.Frontier4DError` are printed as one line, without a traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import warnings
from pathlib import Path

from frontier4d import __version__, interrupt
from frontier4d.errors import Frontier4DError, Frontier4DWarning

COMMANDS: tuple[str, ...] = (  # one module per command, in --help order; a new command is one line here
    "frontier4d.cli.bench",
    "frontier4d.cli.maps",
    "frontier4d.cli.evaluate",
    "frontier4d.cli.evaluate_report",
    "frontier4d.cli.compare",
    "frontier4d.cli.train",
    "frontier4d.cli.imitate",
    "frontier4d.cli.demo",
    "frontier4d.cli.oracle",
    "frontier4d.cli.oracle_ratio",
    "frontier4d.cli.scalability",
    "frontier4d.cli.reproduce",
    "frontier4d.cli.next_goal",
    "frontier4d.cli.replay",
)


class _Parser(argparse.ArgumentParser):
    """One clear error line (exit code 2) with the usage of the command at fault; no abbreviated
    options (``--jso`` is not ``--json``: a later option could make it ambiguous)."""

    _sub = False  # a subcommand: it reports its own unknown arguments (its subcommands report theirs first)

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        self.print_usage(sys.stderr)
        self.exit(2, f"frontier4d: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        ns, extra = super().parse_known_args(args, namespace)
        if extra and self._sub:  # with this subcommand's usage, not the top-level one
            self.error(f"unrecognized arguments: {' '.join(extra)}")
        return ns, extra


def path_arg(text: str) -> Path:
    """``type=`` of a file or folder argument: an empty one (e.g. an unset shell variable) is a usage
    error, not the current folder."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path")
    return Path(text)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="frontier4d", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"frontier4d {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:  # by name: each command's module loads its own dependencies
        importlib.import_module(name).register(sub)
    _mark_subcommands(parser)
    return parser


def _mark_subcommands(parser: argparse.ArgumentParser) -> None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                child._sub = True
                _mark_subcommands(child)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, Frontier4DWarning):  # one line, without the source location
        print(f"frontier4d: warning: {message}", file=sys.stderr if file is None else file)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


_default_showwarning = warnings.showwarning


def os_error_message(exc: OSError) -> str:
    """``PATH: reason`` of an OSError (``PATH -> PATH2: reason`` for a rename), or its reason alone."""
    reason = exc.strerror or str(exc)
    if exc.filename is None:
        return reason
    where = os.fsdecode(exc.filename)
    if exc.filename2 is not None:
        where = f"{where} -> {os.fsdecode(exc.filename2)}"
    return f"{where}: {reason}"


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail a second time."""
    try:
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (kept open until exit)
    except OSError:
        pass


def main(argv: list[str] | None = None) -> int:
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        with interrupt.installed():
            try:
                rc = int(args.func(args) or 0)
                sys.stdout.flush()  # a closed or full stdout fails here, inside the handlers below
                return rc
            except Exception:
                interrupt.check()  # an error raised by a Ctrl-C in disguise is an interrupt
                raise
    except Frontier4DError as exc:
        print(f"frontier4d: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # stdout's reader went away (`frontier4d compare ... | head`): as a shell
        _silence_stdout()  # tool killed by SIGPIPE, no message
        return 128 + 13
    except OSError as exc:  # a file the command must write or read (permissions, a folder in the way,
        # a full disk): what was saved so far stays saved
        print(f"frontier4d: error: {os_error_message(exc)}", file=sys.stderr)
        if exc.errno == errno.ENOSPC and exc.filename is None:  # stdout itself is full: drop its buffer
            _silence_stdout()
        return 1
    except KeyboardInterrupt:
        print("frontier4d: interrupted", file=sys.stderr)
        return 130
