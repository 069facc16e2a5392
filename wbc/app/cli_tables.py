"""The tables ``wbc run`` and ``wbc bench`` print (rich); every number with its unit."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from wbc.app.recorder import PAPER_ORIENTATION_ERROR_RAD, PAPER_POSITION_ERROR_M


def _mm(x: float | None) -> str:
    return "—" if x is None else f"{x * 1e3:.4f}"


def _rad(x: float | None) -> str:
    return "—" if x is None else f"{x:.2e}"


def tracking_table(summary: dict) -> Table:
    """Per tracked task, the max and mean position (mm) and orientation (rad) errors."""
    table = Table(
        title=f"{summary['scenario']} on {summary['robot']} ({summary['sim']} sim, "
        f"solver {summary['solver']}, {summary['ticks']} ticks of {summary['dt'] * 1e3:g} ms)",
        title_justify="left",
    )
    for col in ("task", "max pos (mm)", "mean pos (mm)", "max ori (rad)", "mean ori (rad)"):
        table.add_column(col, justify="right" if col != "task" else "left")
    for name, e in summary["tasks"].items():
        table.add_row(
            name,
            _mm(e["max_position_error_m"]),
            _mm(e["mean_position_error_m"]),
            _rad(e["max_orientation_error_rad"]),
            _rad(e["mean_orientation_error_rad"]),
        )
    table.add_row(
        "paper (Park & Lee 2015)",
        f"{PAPER_POSITION_ERROR_M * 1e3:.2f}",
        "",
        f"{PAPER_ORIENTATION_ERROR_RAD:.0e}",
        "",
        style="dim",
    )
    return table


def _contact_rows(info: Table, contact: dict) -> None:
    slip = f"{contact['max_slip_m'] * 1e3:.4f} / {contact['max_lift_m'] * 1e3:.4f} mm"
    info.add_row("contact: max slip / lift", slip)
    fn, frac = contact["min_normal_force_N"], contact["time_in_contact_fraction"]
    info.add_row("contact: min normal force", "—" if fn is None else f"{fn:.1f} N")
    share = "—" if frac is None else f"{frac * 100:.1f} % of ticks"
    info.add_row("contact: time in contact", share)


def summary_table(summary: dict, peak_by_limb: dict[str, float]) -> Table:
    """The run's other results: fall, drift, contact, disturbances, agreement, τ, timing."""
    ag, tq, tm = summary["agreement"], summary["torque"], summary["timing_ms"]
    info = Table(show_header=False, title="summary", title_justify="left")
    info.add_column("what")
    info.add_column("value", justify="right")
    info.add_row("fell", str(summary["fell"]))
    info.add_row("feet max drift", f"{summary['feet_max_drift_m'] * 1e3:.5f} mm")
    if summary.get("contact") is not None:
        _contact_rows(info, summary["contact"])
    dist = summary.get("disturbances") or {}
    if dist.get("push") or dist.get("mass_error") or dist.get("noise"):
        push = dist.get("push")
        text = "none" if not push else f"{push['force_N']:g} N at {push['t_s']:g} s"
        info.add_row(
            "push / mass error / noise σ",
            f"{text} / {dist['mass_error'] * 100:+g} % / {dist['noise']:g}",
        )
    info.add_row(
        "ticks compared / with limits active",
        f"{ag['ticks_compared']} / {ag['ticks_limits_active']} ticks",
    )
    rel = f"{ag['max_rel_qdd_diff_inactive']:.2e}"
    info.add_row("max relative q̈ difference, no limit active", rel)
    info.add_row("max |τ|", f"{tq['max_abs_Nm']:.2f} N·m")
    info.add_row(
        "max Δτ per tick at switch / elsewhere",
        f"{tq['max_jump_at_switch_Nm']:.4f} / {tq['max_jump_elsewhere_Nm']:.4f} N·m",
    )
    tick = f"{tm['median_tick']:.3f} / {tm['p99_tick']:.3f} ms"
    info.add_row("controller tick median / p99", tick)
    for name, counts in (summary.get("statuses") or {}).items():
        text = ", ".join(f"{status} {n}" for status, n in sorted(counts.items()))
        info.add_row(f"{name} statuses (ticks)", text)
    for limb, peak in peak_by_limb.items():
        info.add_row(f"peak |τ| {limb}", f"{peak:.2f} N·m")
    return info


def print_run(summary: dict, peak_by_limb: dict[str, float], console: Console) -> None:
    """Print the tracking table and the summary table of a run."""
    console.print(tracking_table(summary))
    console.print(summary_table(summary, peak_by_limb))


def bench_table(results: dict, names: list[str]) -> Table:
    """Per stage and case, the median / p99 time per tick (µs), sizes and ticks per second."""
    stages: list[str] = []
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
    table.add_row(
        "nv / task rows (count)", *[f"{results[n]['nv']} / {results[n]['rows']}" for n in names]
    )
    for cfg in ("gauss", "qp", "hqp", "both"):
        vals = [results[n]["ticks_per_second"].get(cfg) for n in names]
        if any(v is not None for v in vals):
            table.add_row(f"ticks/s ({cfg})", *["—" if v is None else f"{v:.0f}" for v in vals])
    restarted = [
        f"{n} {cfg} ×{k}" for n in names for cfg, k in results[n].get("restarts", {}).items() if k
    ]
    if restarted:
        table.caption = (
            "restarted from the start state (the state left its physical bounds): "
            + ", ".join(restarted)
        )
    return table


def scale_table(data: dict) -> Table:
    """The ``--scale`` sweep: median tick (µs) per solver against nv and task rows."""
    table = Table(title="median tick (µs) vs size", title_justify="left")
    for col in ("sweep", "nv", "task rows", "gauss (µs)", "qp (µs)", "hqp (µs)"):
        table.add_column(col, justify="right" if col != "sweep" else "left")
    sweeps = (
        ("robot", data["nv"]),
        ("talos + chains", data.get("chains", {})),
        ("talos + extra tasks", data["tasks"]),
    )
    for kind, entries in sweeps:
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
    return table
