"""`gyrocopter` command line: dispatches to one module per subcommand.

Each subcommand lives in ``gnuradio.gyrocopter.cli.<name>`` and defines
``add_arguments(parser)`` and ``run(args) -> int``, plus a module docstring
whose first line is the help text.
"""
from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = (
    "demo",       # the README's main job on the bundled default
    "detect",     # pulse_detector over a SigMF recording
    "simulate",   # scenario -> SigMF IQ + tlog + ground truth
    "mission",    # closed-loop simulated mission
    "replay",     # headless replay of recorded IQ + telemetry
    "monitor",    # ZMQ subscriber: live table / map
    "crlb",       # CRLB rotation-speed study
    "bench",      # Monte Carlo comparison of methods
    "vehicle",    # simulated multirotor speaking MAVLink over UDP
)


def _load(name):
    try:
        return importlib.import_module(f"gnuradio.gyrocopter.cli.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"gnuradio.gyrocopter.cli.{name}":
            return None
        raise


def build_parser():
    parser = argparse.ArgumentParser(
        prog="gyrocopter",
        description="gr-gyrocopter: localize radio tags with a gyrating multirotor.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        module = _load(name)
        if module is None:
            continue
        doc = (module.__doc__ or name).strip().splitlines()[0]
        p = sub.add_parser(name, help=doc, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"gyrocopter {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
