"""The ``wbc`` command line: ``wbc list``, ``wbc run`` and ``wbc bench``.

Exit codes: 0 success; 2 a user mistake (bad option or value, an output that cannot be written
or would be overwritten, a missing optional dependency, a peer library not set up), reported as
one line on stderr (``--debug`` adds the traceback); 130 interrupted; 141 standard output closed
early (``wbc list --json | head``), quietly, as for a Unix tool stopped by SIGPIPE.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
import traceback
from collections.abc import Sequence

from wbc.app.extras import MissingExtraError, extra_for, missing_message
from wbc.errors import WBCError

#: Exit code of a usage error or any other user mistake.
EXIT_USAGE = 2
#: Exit code when standard output is closed before everything was written (128 + SIGPIPE).
EXIT_BROKEN_PIPE = 141
#: Exit code on Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


def _cmd_list(args: argparse.Namespace) -> int:
    import robots
    import scenarios

    listing = {"robots": robots.describe(), "scenarios": scenarios.describe()}
    if args.json:
        print(json.dumps(listing, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    console = Console()
    for kind, entries in listing.items():
        table = Table(title=kind, title_justify="left")
        table.add_column("name", style="bold")
        table.add_column("description")
        for name, text in entries.items():
            table.add_row(name, text)
        if not entries:
            table.add_row("(none)", "")
        console.print(table)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from wbc.app.cli_run import run_command

    return run_command(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    from wbc.app.cli_bench import bench_command

    return bench_command(args)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help texts end with their default, unless there is none (``None``, a flag, the help).

    Descriptions and epilogs are printed as written (they list cases one per line).
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or not action.option_strings
        ):
            return text
        return f"{text}; default: %(default)s"


def _add_list_parser(sub) -> None:
    p = sub.add_parser("list", help="list robots and scenarios", formatter_class=_HelpFormatter)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_list, subparser=p)


def _add_run_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario in closed loop",
        formatter_class=_HelpFormatter,
        description="Run a scenario in closed loop; print its tracking, agreement and torque\n"
        "summary; write its figure (PNG) and animation (HTML) into --out, named by\n"
        "scenario, robot and every option that differs from its default. An existing\n"
        "output file is an error unless --overwrite.",
    )
    p.add_argument("scenario", help="scenario name (see 'wbc list')")
    p.add_argument("--robot", default="hubo2plus", help="robot name (see 'wbc list')")
    p.add_argument(
        "--solver",
        default="both",
        choices=["gauss", "qp", "hqp", "both"],
        help="closed form, weighted QP, hierarchical QP, or the closed form and its QP twin "
        "compared every tick",
    )
    p.add_argument(
        "--sim",
        default="kinematic",
        choices=["kinematic", "rigid", "mujoco"],
        help="integrate the controller's q̈, apply τ to rigid-contact dynamics, or to MuJoCo "
        "(soft unilateral contacts with friction; needs the 'sim' extra)",
    )
    p.add_argument(
        "--phase2",
        default=None,
        help="mode of the coordinated phase: parallel | blended:<alpha> | serial:left | "
        "serial:right; default: the scene's own (see 'wbc list'; scissors: parallel)",
    )
    _add_limit_options(p)
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="SECONDS",
        help="run time (s); default: the scenario's timeline",
    )
    p.add_argument("--dt", type=float, default=1e-3, metavar="SECONDS", help="control period (s)")
    p.add_argument(
        "--force",
        action="store_true",
        help="run even if dt is too large for the stiffest task gain (dt·√K_p ≥ 1)",
    )
    _add_disturbance_options(p)
    _add_run_output_options(p)
    p.set_defaults(func=_cmd_run, subparser=p)


def _add_limit_options(p: argparse.ArgumentParser) -> None:
    """The options of ``wbc run`` that add limits or tasks to the scene's controller."""
    p.add_argument(
        "--self-collision",
        action="store_true",
        help="keep the robot's collision capsules 2 cm apart (QP inequality rows)",
    )
    p.add_argument(
        "--joint-limits",
        action="store_true",
        help="keep every one-dof joint within its position and velocity limits by maximum "
        "braking at --joint-acceleration (QP bounds on q̈, horizon --dt)",
    )
    p.add_argument(
        "--joint-acceleration",
        type=float,
        default=30.0,
        metavar="RAD_S2",
        help="the joints' braking acceleration with --joint-limits (rad/s², > 0)",
    )
    p.add_argument(
        "--qp-time-budget",
        default=None,
        metavar="MS",
        help="the QP's time budget per tick (ms, > 0, or none; default $WBC_QP_TIME_BUDGET "
        "when set, else none): a tick that runs out of it sends the limit-keeping fallback "
        "(status budget); without a budget a run depends on the simulated time alone, not on "
        "the machine's load",
    )
    p.add_argument(
        "--zero-angular-momentum",
        action="store_true",
        help="regulate the angular momentum about the CoM to zero (scenes that offer it: "
        "scissors, box-carry)",
    )


def _add_disturbance_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--push",
        default=None,
        metavar="N@t",
        help="mujoco: push the torso with N newtons along world +x for 0.1 s from t seconds",
    )
    p.add_argument(
        "--mass-error",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="mujoco: the controller's masses and inertias off by this fraction (0.1 = +10%%)",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="mujoco: Gaussian noise of std SIGMA on the measured q (m, rad) and v (m/s, rad/s)",
    )
    p.add_argument(
        "--substeps",
        type=int,
        default=None,
        metavar="N",
        help="mujoco: physics steps per control tick; default: 2 (0.5 ms at dt = 1 ms)",
    )


def _add_run_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out", metavar="FOLDER", help="folder for the PNG and HTML")
    p.add_argument(
        "--json", default=None, metavar="FILE", help="also write the summary as JSON to FILE "
        "('-': standard output)"
    )  # fmt: skip
    p.add_argument("--no-files", action="store_true", help="write neither PNG nor HTML")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace output files that exist (without it, an existing file is an error)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")


def _add_bench_parser(sub) -> None:
    from wbc.app.bench import CASES

    p = sub.add_parser(
        "bench",
        help="benchmark the control tick, per stage",
        formatter_class=_HelpFormatter,
        description="Time the control tick per stage and solver configuration (µs).",
        epilog="cases (--cases):\n" + "".join(f"  {name}\n" for name in CASES),
    )
    p.add_argument(
        "--cases", nargs="+", default=None, metavar="CASE", help="cases to run (listed below); "
        "default: all"
    )  # fmt: skip
    p.add_argument("--ticks", type=int, default=2000, metavar="N", help="ticks per run (>= 1)")
    p.add_argument("--repeats", type=int, default=1, metavar="N", help="runs per case (>= 1)")
    p.add_argument(
        "--json", default=None, metavar="FILE", help="also write the results as JSON to FILE "
        "('-': standard output)"
    )  # fmt: skip
    p.add_argument(
        "--markdown", default=None, metavar="FILE", help="also write the whole-tick medians "
        "(with --vs, beside the peer's) as a Markdown table with the machine and versions to FILE"
    )  # fmt: skip
    p.add_argument(
        "--vs",
        choices=["placo", "tsid"],
        default=None,
        help="run the same cases in another library, interleaved, with ratios (set it up "
        "first with --setup)",
    )
    p.add_argument(
        "--setup",
        choices=["placo", "tsid"],
        default=None,
        help="one-time set-up of another library's virtual environment",
    )
    p.add_argument(
        "--scale", action="store_true", help="how the tick grows with nv and with the tasks"
    )
    p.add_argument(
        "--plot", default="out/bench_scale.png", metavar="FILE", help="PNG written by --scale"
    )
    p.add_argument("--overwrite", action="store_true", help="replace output files that exist")
    p.add_argument("--quiet", action="store_true", help="no table")
    p.set_defaults(func=_cmd_bench, subparser=p)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wbc`` (one sub-parser per command)."""
    parser = _Parser(
        prog="wbc",
        description="Whole-body control for humanoids (ECTS, Gauss, QP).",
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_list_parser(sub)
    _add_run_parser(sub)
    _add_bench_parser(sub)
    return parser


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The sub-parsers of ``wbc``'s parser, by command name."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _unknown_arguments(parser, args: argparse.Namespace, extras: list[str]) -> str:
    """The one-line message for arguments no parser took, with a suggestion when one is close."""
    target = getattr(args, "subparser", None) or parser
    known = [s for a in target._actions for s in a.option_strings]
    words = [w for w in extras if w.startswith("-")] or extras
    message = f"{target.prog}: error: unknown argument {words[0]!r}"
    close = difflib.get_close_matches(words[0].split("=")[0], known, n=1)
    if close:
        message += f"; did you mean {close[0]!r}?"
    if args.command is None:
        message += f"; the commands are {', '.join(subcommands(parser))}"
    return message + f" (see '{target.prog} --help')"


def _missing_module(exc: ModuleNotFoundError, command: str) -> str | None:
    """One line for a missing optional dependency, or ``None`` if ``exc`` is something else."""
    name = exc.name or ""
    if not name or extra_for(name) is None:
        return None
    return missing_message(name, f"wbc {command}")


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so that the exit flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass  # not a real file (a test's capture): nothing is flushed at exit


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code."""
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:
        print(_unknown_arguments(parser, args, extras), file=sys.stderr)
        return EXIT_USAGE
    if args.command is None:
        print(
            f"wbc: error: give a command: {', '.join(subcommands(parser))} "
            "(e.g. 'wbc run scissors'; see 'wbc --help')",
            file=sys.stderr,
        )
        return EXIT_USAGE
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except (WBCError, MissingExtraError, OSError) as exc:  # OSError: a file that cannot be written
        return _report(args, str(exc))
    except ModuleNotFoundError as exc:
        message = _missing_module(exc, args.command)
        if message is None:
            raise
        return _report(args, message)
    except KeyboardInterrupt:
        print("wbc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _report(args: argparse.Namespace, message: str) -> int:
    if args.debug:
        traceback.print_exc()
    print(f"wbc: error: {message}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
