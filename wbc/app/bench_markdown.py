"""``wbc bench --markdown FILE``: the run's whole-tick medians as one Markdown table.

The table has one row per case and one column per solver configuration (closed form, weighted
QP, HQP, the case's default Scheduler pairing), each cell the median whole tick (µs, reference
update included). Where ``--vs PEER`` ran the case, the peer's tick has its own column and each
of our cells carries the ratio ours / theirs from the interleaved runs. A line above the table
names the command, the machine and the versions of the libraries that set the speed, so the
table can be pasted as it is. :func:`performance_table` works on the dictionary that
``wbc bench --json`` writes, so the same table can be made again from a saved JSON file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

#: Our columns: (header, solver configuration of ``cases.<case>.stages_us.tick_<config>``).
COLUMNS: tuple[tuple[str, str], ...] = (
    ("closed form", "gauss"),
    ("weighted QP", "qp"),
    ("HQP", "hqp"),
)

#: Packages named in the versions line, in this order (keys of ``versions``).
PACKAGES: tuple[str, ...] = ("ects-wbc", "pin", "proxsuite", "numpy")

#: Peer packages named in the versions line (keys of ``vs.versions``).
PEER_PACKAGES: tuple[str, ...] = ("placo", "tsid", "pin")

#: How the table names a peer of ``--vs``.
PEER_LABELS: dict[str, str] = {"placo": "PlaCo", "tsid": "TSID"}


def performance_table(out: Mapping[str, Any], command: str = "wbc bench") -> str:
    """The Markdown table of a ``wbc bench`` result (the ``--json`` dictionary).

    Args:
        out: ``{"cases", "machine", "versions"}`` and, after ``--vs``, ``"vs"`` (the keys of
            ``wbc bench --json``).
        command: The command line that produced ``out``, quoted in the first line.

    Returns:
        A line naming the command, machine and versions, a blank line, and the table (µs).
    """
    vs = out.get("vs") or {}
    peer = PEER_LABELS.get(str(vs.get("peer")), str(vs.get("peer"))) if vs.get("available") else ""
    compared = {
        name: c for name, c in (vs.get("cases") or {}).items() if peer and "skipped" not in c
    }
    header = ["case", "nv"] + ([peer] if peer else []) + [h for h, _ in COLUMNS]
    header += ["default Scheduler", "default p99"]
    rule = "|" + "---|" * len(header)
    lines = [_intro(out, command, peer, vs), "", _row(header), rule]
    for name, case in out["cases"].items():
        lines.append(_row(_case_cells(name, case, compared.get(name), bool(peer))))
    return "\n".join(lines) + "\n"


def command_line(
    cases: Sequence[str] | None, ticks: int, repeats: int, vs: str | None = None
) -> str:
    """The ``wbc bench`` command that runs these cases, as the table's first line quotes it.

    Args:
        cases: The ``--cases`` given (None: every case).
        ticks: ``--ticks``.
        repeats: ``--repeats``.
        vs: ``--vs`` (None: no peer).
    """
    parts = ["wbc bench"]
    if vs:
        parts += ["--vs", vs]
    if repeats != 1:
        parts += ["--repeats", str(repeats)]
    parts += ["--ticks", str(ticks)]
    if cases:
        parts += ["--cases", *cases]
    return " ".join(parts)


def _case_cells(
    name: str, case: Mapping[str, Any], vs_case: Mapping[str, Any] | None, peer_column: bool
) -> list[str]:
    """One row: the case, nv, the peer's tick, our configurations and the default tick."""
    stages = case["stages_us"]
    default = str(case.get("default_tick", "tick_both"))
    cells = [f"`{name}`", str(case["nv"])]
    if peer_column:
        cells.append(_us(vs_case["theirs_us"]) if vs_case else "—")
    configs = [cfg for _, cfg in COLUMNS] + [default[len("tick_") :]]
    for cfg in configs:
        if vs_case and cfg in vs_case["ours_us"]:
            cells.append(f"{_us(vs_case['ours_us'][cfg])} ({vs_case['ratio'][cfg]:.2f}×)")
        elif f"tick_{cfg}" in stages:
            cells.append(_us(stages[f"tick_{cfg}"]["median"]))
        else:
            cells.append("—")
    cells.append(_us(stages[default]["p99"]) if default in stages else "—")
    return cells


def _intro(out: Mapping[str, Any], command: str, peer: str, vs: Mapping[str, Any]) -> str:
    """The line above the table: command, machine, versions, what the cells are."""
    m = out.get("machine", {})
    versions = out.get("versions", {})
    libs = ", ".join(f"{p} {versions[p]}" for p in PACKAGES if versions.get(p))
    text = (
        f"`{command}` on {m.get('cpu', 'an unknown processor')} ({m.get('cores', '?')} logical "
        f"CPUs, {m.get('system', '?')}), Python {m.get('python', '?')}; {libs}"
    )
    peer_versions = vs.get("versions") or {}
    if peer:
        theirs = ", ".join(f"{p} {peer_versions[p]}" for p in PEER_PACKAGES if p in peer_versions)
        text += f"; {peer} in its own environment" + (f" ({theirs})" if theirs else "")
    text += (
        ". Median whole tick (reference update included) in µs"
        + (f"; in parentheses ours / {peer}, from interleaved runs" if peer else "")
        + "; the default Scheduler is the case's default pairing, its p99 in the last column."
    )
    return text


def _us(value: float) -> str:
    return f"{float(value):.0f}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"
