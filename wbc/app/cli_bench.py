"""``wbc bench``: check the arguments, the peer and the outputs first, then time the cases.

Outputs (``--json``, ``--markdown``, ``--plot``) follow the same rules as ``wbc run``'s: checked
before any case runs, an existing file refused unless ``--overwrite``, written atomically.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wbc.app.files import atomic_path, check_output
from wbc.errors import InvalidParameterError, UnknownNameError


def check_bench_arguments(args: argparse.Namespace) -> list[str]:
    """Reject bad ``wbc bench`` values, an unready peer and unwritable outputs at once.

    Returns:
        The case names to run.

    Raises:
        InvalidParameterError: ``--ticks`` or ``--repeats`` < 1; an output that exists (without
            ``--overwrite``) or cannot be written; ``--markdown`` with ``--scale``.
        UnknownNameError: A case name that does not exist.
        PeerUnavailableError: ``--vs PEER`` before ``--setup PEER`` (the message gives the
            set-up command).
    """
    from wbc.app import bench

    if args.ticks < 1 or args.repeats < 1:
        raise InvalidParameterError(
            f"--ticks and --repeats must be >= 1 (a benchmark needs a tick), "
            f"got --ticks {args.ticks} --repeats {args.repeats}"
        )
    names = list(args.cases or bench.CASES)
    for name in names:
        if name not in bench.CASES:
            raise UnknownNameError("benchmark case", name, bench.CASES)
    if args.vs:
        from wbc.app.peers import venv as peers

        peers.peer_python(args.vs)  # raises with the set-up command when not set up
    if args.scale:
        check_output(args.plot, overwrite=args.overwrite, what="--plot")
    if args.json and args.json != "-":
        check_output(args.json, overwrite=args.overwrite, what="--json")
    if args.markdown:
        if args.scale:
            raise InvalidParameterError(
                "--markdown writes the table of the named cases; --scale has its own plot "
                "(--plot) and JSON (--json)"
            )
        check_output(args.markdown, overwrite=args.overwrite, what="--markdown")
    return names


def bench_command(args: argparse.Namespace) -> int:
    """``wbc bench``: ``--setup``, ``--scale`` or the named cases (optionally ``--vs PEER``)."""
    from rich.console import Console

    from wbc.app import bench
    from wbc.app.cli_run import write_json
    from wbc.app.cli_tables import bench_table, scale_table

    console = Console(stderr=bool(args.json == "-"))
    if args.setup:
        from wbc.app.peers import venv as peers

        console.print(f"setting up {args.setup} in {peers.venv_dir(args.setup)} ...")
        peers.setup_peer(args.setup)
        console.print(f"{args.setup} is ready")
        return 0
    names = check_bench_arguments(args)
    if args.scale:
        data = bench.scale(ticks=args.ticks)
        with atomic_path(args.plot) as tmp:
            bench.write_scale_plot(data, tmp)
        if not args.quiet:
            console.print(scale_table(data))
            console.print(f"plot: {Path(args.plot)}")
        if args.json:
            out = {"scale": data, "machine": bench.machine_info(), "versions": bench.versions()}
            write_json(out, args.json)
        return 0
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
        console.print(bench_table(results, names))
        if args.vs:
            bench.print_comparison(out["vs"], console)
    if args.json:
        write_json(out, args.json)
    if args.markdown:
        _write_markdown(args, out)
    return 0


def _write_markdown(args: argparse.Namespace, out: dict) -> None:
    """``--markdown FILE``: the run's table (:mod:`wbc.app.bench_markdown`), written atomically."""
    from wbc.app.bench_markdown import command_line, performance_table
    from wbc.app.files import write_text

    command = command_line(args.cases, args.ticks, args.repeats, args.vs)
    write_text(args.markdown, performance_table(out, command))
