"""The ``toolbox`` command.

Sub-commands:

- ``toolbox fmu info PATH``: the variables of an FMU and its default experiment.
- ``toolbox fmu simulate PATH [--stop T] [--step H] [--start NAME=VALUE ...]
  [--interface cs|me] [--solver euler|rk4] [--input FILE.csv] [--isolate
  [--timeout S]] [--out FILE.csv]``: run one FMU through the master.
- ``toolbox export MODEL [--vehicle NAME] [--fmi 2|3] --out PATH.fmu`` (``quadrotor``, ``dc_motor``).
- ``toolbox linearize MODEL [--vehicle NAME] [--at trim] [--out FILE.json]``.
- ``toolbox study step --controller fuzzy|fuzzy_i|pid|lqr --axis x|y|z|yaw|xyz [--size M] --out DIR``.
- ``toolbox study compare --out DIR [--tuned [DIR]] [--scheduler tcp://HOST:PORT] [--workers N]``.
- ``toolbox study montecarlo [--loop FILE] --samples N [--controllers fuzzy,pid,lqr] [--seed S]
  [--scheduler ADDR] --out DIR``: robustness over random plants, wind, noise (default
  ``studies/montecarlo.toml``).
- ``toolbox tune --controller fuzzy|fuzzy_i|pid|lqr [--objective FILE.toml]
  [--max-evaluations N] --out DIR``: tune a controller on the common objective.
- ``toolbox study margins [--controllers fuzzy,pid,...] [--tuned [DIR]] --out DIR``:
  gain, phase and delay margins of every loop at hover, with Bode plots.
- ``toolbox test FILE.toml [--junit FILE.xml] [--out DIR] [--workers N]
  [--scheduler ADDR]``: step-response requirements checked (exit 1 if any fails).
- ``toolbox fuzzy import|convert|eval|plot PATH ...``: any fuzzy system (MATLAB FIS,
  fuzzylite FLL, IEC 61131-7 FCL) described, converted, evaluated (``--at``, a CSV of
  inputs) and drawn; ``toolbox fuzzy export [--module seed|all|pos_x...] --format
  fis|fcl|fll --out PATH``: the seed's modules.
- ``toolbox ssp simulate FILE.ssp [--stop T] [--step H] [--out FILE.csv]`` and
  ``toolbox ssp export --out FILE.ssp``: systems of FMUs as SSP archives.
- ``toolbox plan --scenario FILE --out DIR``: path planning (chapter 2).
- ``toolbox mission --scenario FILE [--controller fuzzy|fuzzy_i|pid|lqr] [--plant native|fmu]
  --out DIR``: the navigation mission (chapter 4).
- ``toolbox demo --out DIR``: the most complete study available.
- ``toolbox build-fmus --out DIR``: the FMUs the toolbox exports.
"""
from __future__ import annotations

import argparse
import sys

from toolbox.cli.common import _fail
from toolbox.errors import ToolboxError

__all__ = ["main", "console", "EXAMPLES"]

#: the command modules, in the order --help lists them; each has add_parser(sub)
COMMANDS = ("fmu", "demo", "models", "study", "tune", "requirements", "fuzzy", "ssp",
            "navigation")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help with each option's default (where it has one and its text does
    not say it already) and the examples kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if action.option_strings and d not in (None, False, argparse.SUPPRESS) \
                and "default" not in text and action.nargs != 0:
            text += f" (default: {d})"
        return text

class _Parser(argparse.ArgumentParser):
    """argparse with a usage error on one line (exit status 2)."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kw)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

EXAMPLES = {
    "": "toolbox demo\ntoolbox study compare --axis z --controllers fuzzy,pid --out out/cmp\n"
        "toolbox study step --loop studies/loops/dcmotor.toml --controller pi --out out/step\n"
        "toolbox fmu simulate motor.fmu --stop-time 5 --start V=1 --out motor.csv\n"
        "toolbox test studies/specs/fmu_lag.toml --junit lag.xml",
    "fmu": "toolbox fmu info motor.fmu\ntoolbox fmu simulate motor.fmu --stop-time 5",
    "fmu info": "toolbox fmu info fmus/dc_motor_fmi2.fmu",
    "fmu validate": "toolbox fmu validate fmus/dc_motor_fmi2.fmu",
    "fmu simulate": "toolbox fmu simulate fmus/dc_motor_fmi2.fmu --stop-time 5 --start V=1 "
                    "--out w.csv\n"
                    "toolbox fmu simulate stiff.fmu --interface me --solver cvode --stop 1\n"
                    "toolbox fmu simulate lag.fmu --input u.csv --output-interval 0.1",
    "demo": "toolbox demo --out studies/out/demo",
    "export": "toolbox export quadrotor --fmi 3 --out fmus/quadrotor_fmi3.fmu\n"
              "toolbox export dc_motor --out motor.fmu\n"
              "toolbox export quadrotor --co-simulation-only --out quadrotor_cs.fmu\n"
              "toolbox export controller --controller pid --out pid.fmu",
    "linearize": "toolbox linearize quadrotor --out hover.json\ntoolbox linearize dc_motor",
    "study": "toolbox study compare --out out/cmp\ntoolbox study margins --out out/margins",
    "study step": "toolbox study step --controller lqr --axis z --size 2 --out out/z\n"
                  "toolbox study step --loop studies/loops/dcmotor.toml --controller pi "
                  "--out out/pi",
    "study compare": "toolbox study compare --out out/cmp\n"
                     "toolbox study compare --axis x --size 3 --controllers pid,lqr "
                     "--variants nominal,wind --out out/x\n"
                     "toolbox study compare --loop studies/loops/dcmotor.toml --out out/motor\n"
                     "toolbox study compare --study my_compare.toml --out out/mine",
    "study montecarlo": "toolbox study montecarlo --samples 200 --out out/mc\n"
                        "toolbox study montecarlo --loop studies/loops/dcmotor.toml --out "
                        "out/motor-mc",
    "study margins": "toolbox study margins --controllers fuzzy,pid --out out/margins\n"
                     "toolbox study margins --loop studies/loops/dcmotor.toml --out out/m",
    "tune": "toolbox tune --controller pid --max-evaluations 40 --out out/tune\n"
            "toolbox tune --loop studies/loops/dcmotor.toml --controller pi --out out/pi",
    "test": "toolbox test studies/specs/fuzzy.toml --junit fuzzy.xml --out out/spec\n"
            "toolbox test spec.toml -k 'lag and not fmi 3'\ntoolbox test spec.toml --accept",
    "fuzzy": "toolbox fuzzy import tipper.fis --at 2 1\n"
             "toolbox fuzzy plot tipper.fis --out out/tipper\n"
             "toolbox fuzzy export --format fcl --out seed.fcl",
    "fuzzy export": "toolbox fuzzy export --format fis --out seed.fis\n"
                    "toolbox fuzzy export --module all --format fll --out modules/",
    "fuzzy import": "toolbox fuzzy import seed.fis --at 0.5 -0.2",
    "fuzzy convert": "toolbox fuzzy convert tipper.fis tipper.fll",
    "fuzzy eval": "toolbox fuzzy eval tipper.fis --at 2 1 --at 4 5 --mode matlab\n"
                  "toolbox fuzzy eval tipper.fis --inputs points.csv --out tips.csv",
    "fuzzy plot": "toolbox fuzzy plot tipper.fis --out out/tipper\n"
                  "toolbox fuzzy plot shower.fis --surface temp flow --out out/shower",
    "ssp": "toolbox ssp export --out quad.ssp\ntoolbox ssp simulate quad.ssp --stop 5",
    "ssp simulate": "toolbox ssp simulate quad.ssp --stop 5 --out quad.csv",
    "ssp export": "toolbox ssp export --out quad.ssp",
    "plan": "toolbox plan --scenario fig2_11 --out out/plan",
    "mission": "toolbox mission --scenario fig4_11 --controller fuzzy --out out/mission\n"
               "toolbox mission --scenario fig4_18 --mode spheres --radius 2 --out out/m",
    "build-fmus": "toolbox build-fmus --out fmus",
}

def _explain(parser: argparse.ArgumentParser, path: str = "", help_text: str = "") -> None:
    """Every command's --help: its one-line help as the description and its
    examples as the epilog."""
    if help_text and not parser.description:
        parser.description = help_text
    if path in EXAMPLES:
        parser.epilog = "examples:\n" + "\n".join(f"  {line}"
                                                  for line in EXAMPLES[path].splitlines())
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            for name, sp in a.choices.items():
                _explain(sp, f"{path} {name}".strip(), helps.get(name, ""))


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="toolbox", description="Co-simulation and control design: FMUs, CasADi "
                 "models, fuzzy, PID and LQR controllers, studies, path planning and missions "
                 "(the quad-rotor of Min's dissertation, and your own plant through a loop "
                 "file).")
    from toolbox import __version__

    ap.add_argument("--version", action="version", version=f"toolbox {__version__}")
    ap.add_argument("--quiet", "-q", action="store_true",
                    help="no progress bars (they are drawn on stderr, and only on a terminal)")
    sub = ap.add_subparsers(dest="command", required=True)
    import importlib

    for name in COMMANDS:
        importlib.import_module(f"toolbox.cli.{name}").add_parser(sub)
    _explain(ap)
    return ap


_reported = False         # "toolbox: interrupted" printed by this process

def _report_signal(signum: int) -> int:
    global _reported
    import signal

    if not _reported:
        _reported = True
        word = "interrupted" if signum == signal.SIGINT else "terminated"
        print(f"toolbox: {word}", file=sys.stderr, flush=True)
    return 128 + signum

def _dispatch(argv) -> int:
    from toolbox import runtime

    runtime.checkpoint()             # a signal that came before the command began
    try:       # building the parser imports the toolbox: Ctrl-C may come here too
        args = _parser().parse_args(argv)
    except SystemExit as exc:        # a usage error (2) or --help (0)
        if runtime.interrupted():      # not argparse's: a signal's
            raise
        return exc.code if isinstance(exc.code, int) else 2
    runtime.sweep_stale()            # what killed runs left in the temporary directory
    return args.func(args)

def main(argv: list[str] | None = None) -> int:
    """Run one ``toolbox`` command; its exit status. SIGINT and SIGTERM end
    it with 130 and 143 and one line, whenever they come (an exception a
    library dropped included); user errors are one line and 2."""
    from toolbox import runtime

    with runtime.handling_signals():
        try:
            code = _dispatch(argv)
            runtime.checkpoint()          # a signal whose exception was dropped
            return code
        except BaseException as exc:
            sig = runtime.interrupted()
            if sig is not None:           # whatever it surfaced as
                return _report_signal(sig)
            if isinstance(exc, KeyboardInterrupt):     # not through our handler
                return _report_signal(2)
            if isinstance(exc, ToolboxError):
                return _fail(str(exc))
            if isinstance(exc, BrokenPipeError):   # `toolbox ... | head`: the reader has gone
                import os

                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no flush error
                return 0
            if isinstance(exc, OSError) and exc.filename is not None:
                return _fail(f"{exc.strerror or exc}: '{exc.filename}'")
            if isinstance(exc, OSError) and exc.errno == 28:      # ENOSPC on a stream
                import os

                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return _fail(f"standard output could not be written: {exc.strerror}")
            raise

def _late(signum, frame):
    """After the command: a signal ends the process at once, with its line."""
    import os

    try:
        sys.stdout.flush()
    except Exception:
        pass
    _report_signal(signum)
    os._exit(128 + signum)

def console() -> int:
    """The ``toolbox`` executable: :func:`main`, with signals that come
    after the command, while its output is flushed, ending the process with
    their status and line, not a traceback; once it is flushed they are
    ignored (the command's status stands)."""
    import faulthandler
    import signal

    # a crash (an FMU's segfault in this process) says where on stderr, with the
    # one line of the FMU block that was running (toolbox.core.compiled)
    try:
        faulthandler.enable(file=sys.stderr)
    except (ValueError, OSError, AttributeError):     # stderr is no file
        pass
    for s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _late)
    try:
        code = main()
    except KeyboardInterrupt:          # raised while main's handlers were being swapped
        code = _report_signal(signal.SIGINT)
    if code in (128 + signal.SIGINT, 128 + signal.SIGTERM):
        # a signal ended the command: its exit handlers run (temporary folders
        # are removed), but not the interpreter's teardown, where libraries
        # interrupted midway may fail (seen: a fatal error in CasADi's finaliser)
        import atexit
        import os

        try:
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        os._exit(code)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError as exc:              # stdout on a full disk (or /dev/full)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return _fail(f"standard output could not be written: {exc.strerror}")
    # the command is over, its output whole: a signal from here on would come
    # while the interpreter tears down, where Python puts the default actions
    # back (the process would die of it, silently, status -2). Ignored (for
    # the whole process: a mask would hold it in this thread only, and
    # numpy's threads would take it), the command's status stands
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    return code
