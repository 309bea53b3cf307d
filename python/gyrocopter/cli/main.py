"""`gyrocopter` command line: dispatches to one module per subcommand.

Each subcommand lives in ``gnuradio.gyrocopter.cli.<name>`` and defines
``add_arguments(parser)`` and ``run(args) -> int``, plus a module docstring
whose first line is the help text. The grammar every subcommand follows
(``-o/--output DIR``, the scenario positional, ``--quiet``, ``--json``, where
outputs go) and how errors look are in docs/cli.md: a bad option, file or
key is one line on stderr naming it, exit status 2, never a traceback; an
unexpected exception is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .signals import EXIT_INTERRUPTED  # noqa: F401  (Ctrl-C: 128 + SIGINT; callers import it here)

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
    "fly",        # site file: pre-flight check, live flowgraph
    "clip",       # confirmation clip: a tag's channel as audio + spectrogram
    "recover",    # metadata for a .sigmf-data.partial of an older version
    "survey",     # sorties with battery swaps until every tag is localized
)

# flags of earlier versions: a one-line hint instead of argparse's "unrecognized"
SCENARIO_POSITIONAL = "the SCENARIO positional (e.g. `gyrocopter {} field_trial`)"
RENAMED = {
    "demo": {"--seconds": "--duration", "--scenario": SCENARIO_POSITIONAL.format("demo")},
    "bench": {"--scenario": SCENARIO_POSITIONAL.format("bench")},
    "monitor": {"--save-map": "-o/--output DIR (the map is DIR/monitor_map.png)"},
}

EXIT_USAGE = 2          # bad option, file, key or environment (argparse's own status)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``gyrocopter CMD: error: ... (see --help)``."""

    def error(self, message):
        from .options import one_line
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)} "
                              f"(see {self.prog} --help)\n")


def _load(name):
    try:
        return importlib.import_module(f"gnuradio.gyrocopter.cli.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"gnuradio.gyrocopter.cli.{name}":
            return None
        raise


def build_parser():
    parser = Parser(
        prog="gyrocopter",
        description="gr-gyrocopter: localize radio tags with a gyrating multirotor. "
                    "Every command: -o/--output DIR, --quiet, --json (docs/cli.md).")
    from ..core.version import __version__
    parser.add_argument("--version", action="version", version=f"gyrocopter {__version__}",
                        help="print the module's version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parser.commands = {}
    for name in SUBCOMMANDS:
        module = _load(name)
        if module is None:
            continue
        doc = (module.__doc__ or name).strip().splitlines()[0]
        p = sub.add_parser(name, help=doc, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
        parser.commands[name] = p
    return parser


def _renamed_flag(argv):
    renamed = RENAMED.get(argv[0], {})
    for arg in argv[1:]:
        if arg == "--":
            break
        flag = arg.split("=", 1)[0]
        if flag in renamed:
            return flag, renamed[flag]
    return None


def known_errors():
    """The exception classes that mean bad input or environment, not a bug."""
    from ..core.scenario import ScenarioError
    from ..recordings.recording import RecordingError
    errors = [ValueError, ScenarioError, RecordingError, OSError]  # OSError: files, ports
    try:
        import zmq
        errors.append(zmq.ZMQError)
    except ImportError:                       # pragma: no cover - pyzmq is a dependency
        pass
    return tuple(errors)


def describe_error(exc):
    """One line for a known error: the file or endpoint, then what is wrong."""
    from .options import one_line
    if isinstance(exc, OSError) and exc.strerror:   # errno set: "[Errno 98] ..." reads badly
        where = exc.filename if exc.filename is not None else None
        return one_line(f"{where}: {exc.strerror}" if where else exc.strerror)
    return one_line(exc) or type(exc).__name__


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] in SUBCOMMANDS:
        renamed = _renamed_flag(argv)
        if renamed is not None:
            print(f"gyrocopter {argv[0]}: error: {renamed[0]} is now {renamed[1]} "
                  f"(see gyrocopter {argv[0]} --help)", file=sys.stderr)
            return EXIT_USAGE
    args, extra = parser.parse_known_args(argv)
    if extra:                           # reported by the subcommand, naming it
        command = parser.commands.get(getattr(args, "command", None), parser)
        command.error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_USAGE
    from .signals import install_stop_signals, interrupted_by, interrupted_status
    install_stop_signals()
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt as exc:
        print(f"gyrocopter {args.command}: interrupted ({interrupted_by(exc)})", file=sys.stderr)
        return interrupted_status(exc)
    except Exception as exc:
        # an ImportError raised on purpose (no module name: e.g. "reading a GeoTIFF
        # needs rasterio (apt-get install python3-rasterio)") is the environment;
        # one from the import system itself is a broken installation: traceback
        optional_dependency = isinstance(exc, ImportError) and exc.name is None
        if not (isinstance(exc, known_errors()) or optional_dependency):
            raise
        print(f"gyrocopter {args.command}: error: {describe_error(exc)}", file=sys.stderr)
        from ..core.files import OutputWriteError
        if isinstance(exc, OutputWriteError):
            print(f"gyrocopter {args.command}: the outputs are incomplete; free some space (or "
                  f"raise the file-size limit) and rerun the same command with --force, or "
                  f"with -o another folder", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
