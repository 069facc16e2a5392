"""The ``wbc`` command line: ``wbc list`` (and, as they land, ``run`` and ``bench``).

Every user mistake gives one line on stderr and exit code 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Sequence

from wbc.errors import WBCError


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


def _print_run(summary: dict, peak_by_limb: dict[str, float], console) -> None:
    from rich.table import Table

    from wbc.app.recorder import PAPER_ORIENTATION_ERROR_RAD, PAPER_POSITION_ERROR_M

    def mm(x):
        return "—" if x is None else f"{x * 1e3:.4f}"

    def rad(x):
        return "—" if x is None else f"{x:.2e}"

    table = Table(
        title=f"{summary['scenario']} on {summary['robot']} ({summary['sim']} sim, "
        f"solver {summary['solver']}, {summary['ticks']} ticks)",
        title_justify="left",
    )
    for col in ("task", "max pos (mm)", "mean pos (mm)", "max ori (rad)", "mean ori (rad)"):
        table.add_column(col, justify="right" if col != "task" else "left")
    for name, e in summary["tasks"].items():
        table.add_row(
            name,
            mm(e["max_position_error_m"]),
            mm(e["mean_position_error_m"]),
            rad(e["max_orientation_error_rad"]),
            rad(e["mean_orientation_error_rad"]),
        )
    table.add_row(
        "paper (Park & Lee 2015)",
        f"{PAPER_POSITION_ERROR_M * 1e3:.2f}",
        "",
        f"{PAPER_ORIENTATION_ERROR_RAD:.0e}",
        "",
        style="dim",
    )
    console.print(table)
    ag, tq, tm = summary["agreement"], summary["torque"], summary["timing_ms"]
    info = Table(show_header=False, title="summary", title_justify="left")
    info.add_column("what")
    info.add_column("value", justify="right")
    info.add_row("fell", str(summary["fell"]))
    info.add_row("feet max drift", f"{summary['feet_max_drift_m'] * 1e3:.5f} mm")
    contact = summary.get("contact")
    if contact is not None:
        info.add_row("contact: max slip / lift", _slip_text(contact))
        fn, frac = contact["min_normal_force_N"], contact["time_in_contact_fraction"]
        info.add_row("contact: min normal force", "—" if fn is None else f"{fn:.1f} N")
        info.add_row("contact: time in contact", "—" if frac is None else f"{frac:.3f}")
    dist = summary.get("disturbances") or {}
    if dist.get("push") or dist.get("mass_error") or dist.get("noise"):
        push = dist.get("push")
        text = "none" if not push else f"{push['force_N']:g} N at {push['t_s']:g} s"
        info.add_row(
            "push / mass error / noise",
            f"{text} / {dist['mass_error']:g} / {dist['noise']:g}",
        )
    info.add_row(
        "ticks compared / limits active", f"{ag['ticks_compared']} / {ag['ticks_limits_active']}"
    )
    info.add_row("max rel q̈ diff, nothing active", f"{ag['max_rel_qdd_diff_inactive']:.2e}")
    info.add_row("max |τ|", f"{tq['max_abs_Nm']:.2f} N·m")
    info.add_row(
        "max Δτ per tick at switch / elsewhere",
        f"{tq['max_jump_at_switch_Nm']:.4f} / {tq['max_jump_elsewhere_Nm']:.4f} N·m",
    )
    info.add_row("tick median / p99", f"{tm['median_tick']:.3f} / {tm['p99_tick']:.3f} ms")
    for limb, peak in peak_by_limb.items():
        info.add_row(f"peak |τ| {limb}", f"{peak:.2f} N·m")
    console.print(info)


def _slip_text(contact: dict) -> str:
    return f"{contact['max_slip_m'] * 1e3:.4f} / {contact['max_lift_m'] * 1e3:.4f} mm"


def _cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    import scenarios
    from wbc.app.runner import run_setup

    console = Console(stderr=bool(args.json == "-"))
    _check_run_arguments(args)
    factory = scenarios.get(args.scenario)
    setup = factory(args.robot, phase2=args.phase2)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=True, disable=args.quiet) as progress:
        bar = progress.add_task(f"{args.scenario} on {setup.robot.name}", total=1)

        def report(done: int, total: int) -> None:
            progress.update(bar, completed=done, total=total)

        result = run_setup(
            setup,
            solver=args.solver,
            sim=args.sim,
            dt=args.dt,
            duration=args.duration,
            progress=report,
            push=args.push,
            mass_error=args.mass_error,
            noise=args.noise,
            sim_options=_sim_options(args),
        )
    summary = result.summary
    tau_peak = result.recorder.peak_abs_tau  # over every tick, however many were kept
    peak = {limb: float(tau_peak[idx].max()) for limb, idx in setup.robot.limb_indices().items()}
    summary["torque"]["peak_abs_by_limb_Nm"] = peak
    out = Path(args.out)
    files = {}
    if not args.no_files:
        files = _write_files(result, setup, summary, out, console)
    summary["files"] = files
    if not args.quiet:
        _print_run(summary, peak, console)
        for kind, path in files.items():
            console.print(f"{kind}: {path}")
    if args.json:
        _write_json(summary, args.json)
    return 0


def _write_json(obj: dict, dest: str) -> None:
    """Write ``obj`` as indented JSON to the file ``dest`` (``-``: standard output)."""
    from pathlib import Path

    text = json.dumps(obj, indent=2)
    if dest == "-":
        print(text)
        return
    Path(dest).parent.mkdir(parents=True, exist_ok=True)
    Path(dest).write_text(text + "\n", encoding="utf-8")


def _check_run_arguments(args: argparse.Namespace) -> None:
    """Reject bad ``wbc run`` values before the (slow) robot loading and run.

    Raises:
        InvalidParameterError: dt or duration not finite and > 0, a ``--json`` path that is a
            folder or whose parent is not a writable folder, an ``--out`` that is a file.
    """
    import math
    import os
    from pathlib import Path

    from wbc.errors import InvalidParameterError

    if not (math.isfinite(args.dt) and args.dt > 0.0):
        raise InvalidParameterError(f"--dt must be a finite time > 0 s, got {args.dt!r}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise InvalidParameterError(
            f"--duration must be a finite time > 0 s, got {args.duration!r}"
        )
    if args.json and args.json != "-":
        path = Path(args.json)
        if path.is_dir():
            raise InvalidParameterError(f"--json {args.json!r} is a folder; give a file name")
        parent = path.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent  # the first existing ancestor must take the new folders
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise InvalidParameterError(
                f"--json {args.json!r} cannot be written: {str(parent)!r} is not a writable folder"
            )
    if not args.no_files and Path(args.out).exists() and not Path(args.out).is_dir():
        raise InvalidParameterError(f"--out {args.out!r} is a file; give a folder")


def _sim_options(args: argparse.Namespace) -> dict:
    """Simulator keyword arguments from ``wbc run`` options."""
    from wbc.errors import InvalidParameterError

    if args.substeps is None:
        return {}
    if args.sim != "mujoco":
        raise InvalidParameterError(f"--substeps needs --sim mujoco (got --sim {args.sim})")
    return {"substeps": args.substeps}


def _write_files(result, setup, summary: dict, out, console) -> dict[str, str]:
    files: dict[str, str] = {}
    name = summary["scenario"]
    try:
        from wbc.app.plots import write_figure

        title = f"{name} on {summary['robot']}: {summary['sim']} sim, solver {summary['solver']}"
        files["figure"] = str(
            write_figure(result.recorder, setup.robot.limb_indices(), out / f"{name}.png", title)
        )
    except ImportError:
        console.print("figure skipped: matplotlib is not installed (pip install 'ects-wbc[viz]')")
    try:
        import meshcat  # noqa: F401

        from wbc.app.viewer import write_animation

        if setup.robot.visual_model is not None:
            dt = summary["dt"] * result.keep_every
            files["animation"] = str(
                write_animation(setup.robot, result.qs, dt, out / f"{name}.html", title=name)
            )
    except ImportError:
        console.print("animation skipped: meshcat is not installed (pip install 'ects-wbc[viz]')")
    return files


def _cmd_bench(args: argparse.Namespace) -> int:

    from rich.console import Console
    from rich.table import Table

    from wbc import bench

    console = Console(stderr=bool(args.json == "-"))
    if args.setup:
        from wbc.app.peers import venv as peers

        console.print(f"setting up {args.setup} in {peers.peer_dir(args.setup)} ...")
        peers.setup_peer(args.setup)
        console.print(f"{args.setup} is ready")
        return 0
    if args.scale:
        data = bench.scale(ticks=min(args.ticks, 500))
        plot = bench.write_scale_plot(data, args.plot)
        if not args.quiet:
            table = Table(title="median tick (µs) vs size", title_justify="left")
            for col in ("sweep", "nv", "rows", "gauss", "qp", "hqp"):
                table.add_column(col, justify="right" if col != "sweep" else "left")
            for kind, entries in (("robot", data["nv"]), ("extra tasks", data["tasks"])):
                for key, d in entries.items():
                    t = d["tick_us"]
                    table.add_row(
                        f"{kind} {key}",
                        str(d["nv"]),
                        str(d["rows"]),
                        f"{t['gauss']:.0f}",
                        f"{t['qp']:.0f}",
                        f"{t['hqp']:.0f}",
                    )
            console.print(table)
            console.print(f"plot: {plot}")
        if args.json:
            _write_json(
                {"scale": data, "machine": bench.machine_info(), "versions": bench.versions()},
                args.json,
            )
        return 0
    names = args.cases or list(bench.CASES)
    for name in names:
        if name not in bench.CASES:
            from wbc.errors import UnknownNameError

            raise UnknownNameError("benchmark case", name, bench.CASES)
    results = {}
    for name in names:
        if not args.quiet:
            console.print(f"[dim]running {name} ({args.repeats} × {args.ticks} ticks)...[/dim]")
        results[name] = bench.run_case(name, ticks=args.ticks, repeats=args.repeats)
    out = {"cases": results, "machine": bench.machine_info(), "versions": bench.versions()}
    if args.vs:
        out["vs"] = bench.compare_with(
            args.vs,
            names,
            ticks=args.ticks,
            repeats=args.repeats,
            ours=results,
            console=None if args.quiet else console,
        )
    if not args.quiet:
        stages = []
        for r in results.values():
            stages += [s for s in r["stages_us"] if s not in stages]
        table = Table(title="median / p99 per tick (µs)", title_justify="left")
        table.add_column("stage")
        for name in names:
            table.add_column(name, justify="right")
        for stage in stages:
            cells = []
            for name in names:
                st = results[name]["stages_us"].get(stage)
                cells.append("—" if st is None else f"{st['median']:.0f} / {st['p99']:.0f}")
            table.add_row(stage, *cells)
        table.add_row("nv / rows", *[f"{results[n]['nv']} / {results[n]['rows']}" for n in names])
        for cfg in ("gauss", "qp", "hqp", "both"):
            vals = [results[n]["ticks_per_second"].get(cfg) for n in names]
            if any(v is not None for v in vals):
                table.add_row(f"ticks/s ({cfg})", *["—" if v is None else f"{v:.0f}" for v in vals])
        console.print(table)
        if args.vs:
            bench.print_comparison(out["vs"], console)
    if args.json:
        _write_json(out, args.json)
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wbc``."""
    parser = _Parser(prog="wbc", description="Whole-body control for humanoids (ECTS, Gauss, QP).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list robots and scenarios")
    p_list.add_argument("--json", action="store_true", help="machine-readable output")
    p_list.set_defaults(func=_cmd_list)

    p_run = sub.add_parser("run", help="run a scenario in closed loop")
    p_run.add_argument("scenario", help="scenario name (see 'wbc list')")
    p_run.add_argument("--robot", default="hubo2plus", help="robot name (default hubo2plus)")
    p_run.add_argument(
        "--solver",
        default="both",
        choices=["gauss", "qp", "hqp", "both"],
        help="closed form, QP, hierarchical QP, or both compared (default)",
    )
    p_run.add_argument(
        "--sim",
        default="kinematic",
        choices=["kinematic", "rigid", "mujoco"],
        help="integrate the controller's q̈, apply τ to rigid-contact dynamics, or to MuJoCo "
        "(soft unilateral contacts with friction; pip install 'ects-wbc[sim]')",
    )
    p_run.add_argument(
        "--push",
        default=None,
        metavar="N@t",
        help="mujoco: push the torso with N newtons along world +x for 0.1 s from t seconds",
    )
    p_run.add_argument(
        "--mass-error",
        type=float,
        default=0.0,
        help="mujoco: the controller's masses and inertias off by this fraction (0.1 = +10%%)",
    )
    p_run.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="mujoco: Gaussian noise of std SIGMA on the measured q (m, rad) and v (m/s, rad/s)",
    )
    p_run.add_argument(
        "--substeps",
        type=int,
        default=None,
        help="mujoco: physics steps per control tick (default 2: 0.5 ms at dt = 1 ms)",
    )
    p_run.add_argument(
        "--phase2",
        default=None,
        help="mode of the coordinated phase: parallel | blended:<alpha> | serial:left | "
        "serial:right (default: the scene's own, see 'wbc list'; scissors: parallel)",
    )
    p_run.add_argument("--duration", type=float, default=None, help="run time (s)")
    p_run.add_argument("--dt", type=float, default=1e-3, help="control period (s), default 1e-3")
    p_run.add_argument("--out", default="out", help="folder for the PNG and HTML (default out/)")
    p_run.add_argument(
        "--json",
        default=None,
        metavar="FILE",
        help="write the summary as JSON to FILE ('-' for stdout)",
    )
    p_run.add_argument("--no-files", action="store_true", help="write neither PNG nor HTML")
    p_run.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    p_run.set_defaults(func=_cmd_run)

    p_bench = sub.add_parser("bench", help="benchmark the control tick, per stage")
    p_bench.add_argument(
        "--cases", nargs="+", default=None, metavar="CASE", help="cases to run (default: all)"
    )
    p_bench.add_argument("--ticks", type=int, default=2000, help="ticks per run (default 2000)")
    p_bench.add_argument("--repeats", type=int, default=1, help="runs per case (default 1)")
    p_bench.add_argument(
        "--json",
        default=None,
        metavar="FILE",
        help="write the results as JSON to FILE ('-' for stdout)",
    )
    p_bench.add_argument(
        "--vs",
        choices=["placo", "tsid"],
        default=None,
        help="run the same cases in another library, interleaved, with ratios",
    )
    p_bench.add_argument(
        "--setup",
        choices=["placo", "tsid"],
        default=None,
        help="one-time set-up of another library's virtual environment",
    )
    p_bench.add_argument(
        "--scale",
        action="store_true",
        help="how the tick grows with nv and with the number of tasks",
    )
    p_bench.add_argument(
        "--plot",
        default="out/bench_scale.png",
        help="PNG written by --scale (default out/bench_scale.png)",
    )
    p_bench.add_argument("--quiet", action="store_true", help="no table")
    p_bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except WBCError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written: one line too
        if args.debug:
            traceback.print_exc()
        print(f"wbc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wbc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
