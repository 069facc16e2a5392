"""``wbc run``: check everything a run needs, run it with one BLAS thread, write its files.

Order: the argument values, the optional dependencies and every output location are checked
before the scenario is built; the dt and tick count before the first tick; then the run; then
the files, each written atomically (:mod:`wbc.app.files`).

Output names: ``<out>/<scenario>-<robot>[-<variant>].png`` and ``.html``, where the variant
lists, in the option order of ``wbc run --help``, every option that changes the run and differs
from its default (the phase-2 mode as its value, the others as ``<option>_<value>``), e.g.
``scissors-talos.png`` or ``scissors-hubo2plus-serial_left-sim_mujoco-push_50@1.png``. An
existing file is an error unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

from wbc.app.extras import require
from wbc.app.files import check_output, write_text
from wbc.errors import InvalidParameterError, UnknownRobotError
from wbc.solvers.qp.budget import BUDGET_ENV

#: ``wbc run`` options that do not change what is computed, hence not part of the file names.
NOT_IN_NAME = frozenset(
    {"scenario", "robot", "out", "json", "no_files", "overwrite", "quiet", "force", "debug"}
)

#: Characters kept in a file name; any other becomes ``_``.
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.+@-")


def _clean(text: str) -> str:
    return "".join(c if c in _NAME_CHARS else "_" for c in text)


def scene_options(args: argparse.Namespace, factory) -> dict:
    """The scene factory's keyword arguments of a ``wbc run`` invocation.

    Raises:
        InvalidParameterError: ``--zero-angular-momentum`` for a scene without that option.
    """
    import inspect

    options: dict = {"phase2": args.phase2}
    if getattr(args, "zero_angular_momentum", False):
        if "zero_angular_momentum" not in inspect.signature(factory).parameters:
            raise InvalidParameterError(
                f"scene {args.scenario!r} has no --zero-angular-momentum option; "
                "scenes with it: scissors, box-carry"
            )
        options["zero_angular_momentum"] = True
    return options


def output_stem(args: argparse.Namespace) -> str:
    """``<scenario>-<robot>[-<variant>]`` for a ``wbc run`` invocation (see the module doc)."""
    parser: argparse.ArgumentParser = args.subparser
    parts = [args.scenario, args.robot]
    for action in parser._actions:
        dest = action.dest
        if dest in NOT_IN_NAME or not action.option_strings or dest == "help":
            continue
        value = getattr(args, dest, None)
        if value == action.default:
            continue
        text = f"{value:g}" if isinstance(value, float) else str(value)
        parts.append(text if dest == "phase2" else f"{action.option_strings[0][2:]}_{text}")
    return _clean("-".join(parts))


def planned_outputs(args: argparse.Namespace) -> dict[str, Path]:
    """Every file the run will write, by kind (``figure``, ``animation``, ``json``)."""
    outputs: dict[str, Path] = {}
    if not args.no_files:
        stem = output_stem(args)
        outputs["figure"] = Path(args.out) / f"{stem}.png"
        outputs["animation"] = Path(args.out) / f"{stem}.html"
    if args.json and args.json != "-":
        outputs["json"] = Path(args.json)
    return outputs


def qp_time_budget(text: str | None) -> float | str | None:
    """``--qp-time-budget``: milliseconds (> 0) as seconds, ``none`` as None (no budget), and
    ``"default"`` when the option is not given.

    Raises:
        InvalidParameterError: Neither a finite time > 0 ms nor ``none``.
    """
    if text is None:
        return "default"
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidParameterError(f"--qp-time-budget must be a time > 0 ms or none, got {text!r}")
    return value * 1e-3


def run_time_budget(text: str | None) -> float | str | None:
    """The QP time budget of a ``wbc run`` (s): ``--qp-time-budget`` when given, else
    ``$WBC_QP_TIME_BUDGET`` when set (``"default"``: the QP solver reads it), else none.

    A run is an offline simulation: without a budget its result depends on the simulated time
    alone, not on how loaded the machine is, and it is the same in every process. A budget
    (``--qp-time-budget 2``) shows what a real-time controller with that budget would send on
    this machine.
    """
    if text is None:
        return "default" if os.environ.get(BUDGET_ENV) else None
    return qp_time_budget(text)


def check_run_arguments(args: argparse.Namespace) -> dict[str, Path]:
    """Reject bad ``wbc run`` values, missing dependencies and unwritable outputs at once.

    Returns:
        The planned outputs (see :func:`planned_outputs`), their folders created.

    Raises:
        InvalidParameterError: dt or duration not finite and > 0, a ``--qp-time-budget`` that
            is not a time > 0 ms or ``none``, ``--substeps`` without
            MuJoCo, an ``--out`` that is a file, an output that exists (without
            ``--overwrite``) or cannot be written.
        MissingExtraError: ``--sim mujoco`` without MuJoCo, the figure without matplotlib.
    """
    if not (math.isfinite(args.dt) and args.dt > 0.0):
        raise InvalidParameterError(f"--dt must be a finite time > 0 s, got {args.dt!r}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise InvalidParameterError(
            f"--duration must be a finite time > 0 s, got {args.duration!r}"
        )
    qp_time_budget(args.qp_time_budget)
    if args.substeps is not None and args.sim != "mujoco":
        raise InvalidParameterError(f"--substeps needs --sim mujoco (got --sim {args.sim})")
    if args.sim == "mujoco":
        require("mujoco", "--sim mujoco")
    require("threadpoolctl", "wbc run")
    if not args.no_files:
        require("matplotlib", "the run's figure (skip it with --no-files)")
        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise InvalidParameterError(f"--out {args.out!r} is a file; give a folder")
    outputs = planned_outputs(args)
    for kind, path in outputs.items():
        what = "--json" if kind == "json" else f"the {kind}"
        check_output(path, overwrite=args.overwrite, what=what)
    return outputs


def run_command(args: argparse.Namespace) -> int:
    """``wbc run``: see the module docstring."""
    from rich.console import Console
    from threadpoolctl import threadpool_limits

    import robots
    import scenarios
    from wbc.app.cli_tables import print_run
    from wbc.app.runner import check_timing

    factory = scenarios.get(args.scenario)  # unknown names first: before any folder is made
    if args.robot not in robots.names():
        raise UnknownRobotError(args.robot, robots.names())
    outputs = check_run_arguments(args)
    console = Console(stderr=bool(args.json == "-"))
    setup = factory(args.robot, **scene_options(args, factory))
    check_timing(setup, args.dt, args.duration, force=args.force)
    with threadpool_limits(limits=1):  # small matrices: threads only cost (see the docs)
        result = _run_with_progress(args, setup, console)
    summary = result.summary
    tau_peak = result.recorder.peak_abs_tau  # over every tick, however many were kept
    limbs = setup.robot.limb_indices()
    peak = {limb: float(tau_peak[idx].max()) for limb, idx in limbs.items()}
    summary["torque"]["peak_abs_by_limb_Nm"] = peak
    files = {} if args.no_files else _write_files(result, setup, summary, outputs)
    summary["files"] = files
    if not args.quiet:
        print_run(summary, peak, console)
        for kind, path in files.items():
            console.print(f"{kind}: {path}")
    if args.json:
        write_json(summary, args.json)
    return 0


def _run_with_progress(args: argparse.Namespace, setup, console):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from wbc.app.runner import run_setup

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(),
    )
    scheduler_options: dict[str, object] = {}
    if args.self_collision:
        import robots

        robots.attach_self_collision(setup.robot)
        scheduler_options["self_collision"] = True
    scheduler_options["qp_options"] = {"time_budget": run_time_budget(args.qp_time_budget)}
    if args.joint_limits:
        scheduler_options |= {
            "joint_limits": True,
            "horizon": args.dt,
            "joint_acceleration": args.joint_acceleration,
        }
    with Progress(*columns, console=console, transient=True, disable=args.quiet) as progress:
        bar = progress.add_task(f"{args.scenario} on {setup.robot.name}", total=1)

        def report(done: int, total: int) -> None:
            progress.update(bar, completed=done, total=total)

        return run_setup(
            setup,
            solver=args.solver,
            sim=args.sim,
            dt=args.dt,
            duration=args.duration,
            progress=report,
            push=args.push,
            mass_error=args.mass_error,
            noise=args.noise,
            sim_options={} if args.substeps is None else {"substeps": args.substeps},
            force=args.force,
            scheduler_options=scheduler_options,
        )


def _write_files(result, setup, summary: dict, outputs: dict[str, Path]) -> dict[str, str]:
    from wbc.app.plots import write_figure
    from wbc.app.viewer import write_animation

    name, robot = summary["scenario"], setup.robot
    title = f"{name} on {summary['robot']}: {summary['sim']} sim, solver {summary['solver']}"
    files = {
        "figure": str(
            write_figure(
                result.recorder,
                robot.limb_indices(),
                outputs["figure"],
                title,
                joint_names=robot.joint_names,
            )
        )
    }
    if robot.visual_model is not None:
        dt = summary["dt"] * result.keep_every
        files["animation"] = str(
            write_animation(
                robot,
                result.qs,
                dt,
                outputs["animation"],
                title=f"{name} on {summary['robot']}",
                objects=setup.objects,
                object_poses=result.object_poses,
            )
        )
    return files


def write_json(obj: Any, dest: str) -> None:
    """Write ``obj`` as indented JSON to the file ``dest`` atomically (``-``: standard output)."""
    text = json.dumps(obj, indent=2)
    if dest == "-":
        print(text)
        return
    write_text(dest, text + "\n")
