"""Other whole-body control libraries in their own virtual environments, run as subprocesses.

Each peer lives in its own virtual environment (set up by :mod:`wbc.app.peers.install`, whose
names this module re-exports): :func:`setup` creates it once (``wbc bench --setup placo``), and
:func:`run_peer` runs the peer's case script there (``placo_case.py``) and returns the JSON it
prints. Anything missing or failing raises :class:`~wbc.errors.PeerUnavailableError` with the
command that fixes it, so that ``wbc bench --vs NAME`` can say so and skip the peer.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from wbc.app.peers.install import (
    CASE_ROBOTS,
    MARKER,
    PEERS,
    STANDING_CASES,
    PeerSpec,
    not_set_up_message,
    peer_python,
    peers_root,
    setup,
    setup_failed_message,
    setup_peer,
    spec,
    status,
    venv_dir,
    venv_python,
)
from wbc.errors import PeerRunError, PeerUnavailableError, UnknownNameError


def parse_result(stdout: str, stderr: str = "", returncode: int = 0, peer: str = "peer") -> dict:
    """The result dictionary from a case script's output: its last line that is a JSON object.

    Args:
        stdout: The script's standard output (libraries may print lines before the JSON).
        stderr: Its standard error (quoted in the message on failure).
        returncode: Its exit status.
        peer: Peer name for the messages.

    Returns:
        The parsed JSON object.

    Raises:
        PeerRunError: No JSON object line, a JSON line with an ``"error"`` key, or a non-zero exit.
    """
    result = None
    for line in reversed(stdout.strip().splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                candidate = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(candidate, dict):
                result = candidate
                break
    tail = "\n".join(stderr.strip().splitlines()[-10:])
    if result is None:
        raise PeerRunError(
            f"the {peer} case script printed no JSON result (exit status {returncode})"
            + (f":\n{tail}" if tail else "")
        )
    if "error" in result:
        raise PeerRunError(f"the {peer} case script failed: {result['error']}")
    if returncode != 0:
        raise PeerRunError(f"the {peer} case script exited with status {returncode}:\n{tail}")
    return result


def standing_state(robot_name: str) -> dict[str, Any]:
    """Our standing configuration of a robot by joint name: ``{"base": [7], "joints": {..}}``.

    The peers start from the same configuration as our case (both soles flat at z = 0).
    """
    import robots

    robot = robots.load(robot_name, geometry=False)
    model, q = robot.model, robot.q_standing
    joints = {
        model.names[j]: float(q[model.joints[j].idx_q])
        for j in range(2, model.njoints)
        if model.joints[j].nq == 1
    }
    return {"base": [float(x) for x in q[:7]], "joints": joints}


def peer_state(case: str) -> dict[str, Any]:
    """The state file of a peer's version of ``case``: our standing configuration
    (:func:`standing_state`) and what the case adds (``BenchCase.peer_state``: the bounded
    joints' torque limits of ``talos-torque-bound``).

    Raises:
        UnknownNameError: The case has no peer version.
    """
    if case not in CASE_ROBOTS:
        raise UnknownNameError("peer case", case, CASE_ROBOTS)
    state = standing_state(CASE_ROBOTS[case][0])
    if case in STANDING_CASES:
        return state
    from wbc.app.bench_cases import CASES

    return state | CASES[case]().peer_state


def supports(name: str, case: str) -> bool:
    """Whether peer ``name`` has a version of benchmark case ``case`` (set up or not).

    Raises:
        UnknownNameError: Not a known peer.
    """
    s = spec(name)
    runs = case in STANDING_CASES or case in s.extra_cases
    return s.script is not None and case in CASE_ROBOTS and runs


def case_command(
    name: str,
    case: str,
    ticks: int,
    state_file: str,
    warmup: int = 100,
    contacts: str | None = None,
) -> list[str]:
    """The command line that runs ``case`` in peer ``name`` (needs a set-up peer).

    Raises:
        PeerUnavailableError: The peer is not set up or has no case script.
        UnknownNameError: The case has no peer version.
    """
    s = spec(name)
    python = peer_python(name)
    if s.script is None:
        raise PeerUnavailableError(
            f"{s.label} is installed in {venv_dir(name)} but has no benchmark case script yet"
        )
    if not supports(name, case):
        cases = [c for c in CASE_ROBOTS if supports(name, c)]
        raise UnknownNameError(f"{name} peer case", case, cases)
    from robots.erd_data import robot_file

    urdf = robot_file(CASE_ROBOTS[case][1])
    script = Path(__file__).with_name(s.script)
    return [
        str(python),
        "-I",  # isolated: neither our package nor PYTHONPATH leaks into the peer's interpreter
        str(script),
        case,
        str(int(ticks)),
        "--urdf",
        str(urdf),
        "--state",
        state_file,
        "--warmup",
        str(int(warmup)),
        *(("--contacts", contacts) if contacts else ()),
    ]


def run_peer(
    name: str,
    case: str,
    ticks: int,
    warmup: int = 100,
    timeout: float | None = 600.0,
    contacts: str | None = None,
) -> dict[str, Any]:
    """Run a benchmark case in a peer library and return its result.

    Args:
        name: Peer name (``"placo"``, ``"tsid"``).
        case: Benchmark case, a key of :data:`CASE_ROBOTS`.
        ticks: Timed control ticks.
        warmup: Untimed ticks before them.
        timeout: Seconds before the subprocess is killed.
        contacts: Foot contact model in the peer, None for its default. PlaCo: ``"planar"``
            (default; one 6D wrench per foot, the counterpart of ours) or ``"points"`` (four
            corner point forces per foot). TSID: ``"points"`` only (its ``Contact6d``).

    Returns:
        The script's JSON: ``tick_us`` (the whole tick, reference update included, as in our
        ``tick_*`` stages) and ``tick_no_reference_us`` (each ``median``, ``p99``, ``mean``, ``n``
        in µs), ``nv``, ``failed_solves``, ``max_hand_error_m``, ``sole_drift_m``, ``machine``,
        ``versions``, ``params``.

    Raises:
        PeerUnavailableError: The peer is not set up (the message gives the set-up command).
        PeerRunError: The script failed or printed no result.
        UnknownNameError: Unknown peer or case.
    """
    state = peer_state(case)
    with tempfile.TemporaryDirectory(prefix="wbc-peer-") as tmp:
        state_file = os.path.join(tmp, "state.json")
        with open(state_file, "w", encoding="utf-8") as fh:
            json.dump(state, fh)
        cmd = case_command(name, case, ticks, state_file, warmup, contacts)
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        env.pop("PYTHONPATH", None)
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, env=env, check=False
            )
        except subprocess.TimeoutExpired as exc:
            raise PeerRunError(f"the {name} case {case!r} took more than {timeout} s") from exc
        except OSError as exc:
            raise PeerUnavailableError(
                not_set_up_message(name, f"cannot run {cmd[0]}: {exc}")
            ) from exc
    return parse_result(proc.stdout, proc.stderr, proc.returncode, peer=name)


def main(argv: list[str] | None = None) -> int:
    """``python -m wbc.app.peers.venv setup|status|run ...``: the peers without ``wbc bench``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m wbc.app.peers.venv")
    sub = parser.add_subparsers(dest="command", required=True)
    p_setup = sub.add_parser("setup", help="create a peer's venv and install it")
    p_setup.add_argument("peer", choices=sorted(PEERS))
    p_setup.add_argument("--jobs", type=int, help="parallel compile jobs (TSID's source build)")
    p_status = sub.add_parser("status", help="is a peer set up")
    p_status.add_argument("peer", choices=sorted(PEERS))
    p_run = sub.add_parser("run", help="run a case in a peer, print its JSON")
    p_run.add_argument("peer", choices=sorted(PEERS))
    p_run.add_argument("case", choices=sorted(CASE_ROBOTS))
    p_run.add_argument("--ticks", type=int, default=2000)
    p_run.add_argument("--contacts", choices=("planar", "points"))
    args = parser.parse_args(argv)
    try:
        if args.command == "setup":
            print(json.dumps(setup(args.peer, jobs=args.jobs)))
        elif args.command == "status":
            print(json.dumps(status(args.peer)))
        else:
            print(json.dumps(run_peer(args.peer, args.case, args.ticks, contacts=args.contacts)))
    except PeerUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = [
    "CASE_ROBOTS",
    "MARKER",
    "PEERS",
    "PeerSpec",
    "case_command",
    "main",
    "not_set_up_message",
    "parse_result",
    "peer_python",
    "peer_state",
    "peers_root",
    "run_peer",
    "setup",
    "setup_failed_message",
    "setup_peer",
    "spec",
    "standing_state",
    "status",
    "supports",
    "venv_dir",
    "venv_python",
]
