"""Other whole-body control libraries in their own virtual environments, run as subprocesses.

PlaCo 0.10.2 needs pinocchio 3.8 and TSID 1.10.0 needs exactly pinocchio 4.0.0, while we run on
4.1, so each peer lives in a virtual environment under ``~/.cache/ects-wbc/peers/NAME`` (or
``$ECTS_WBC_PEERS_DIR/NAME``). :func:`setup` creates it once (``wbc bench --setup placo``);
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wbc.errors import PeerRunError, PeerUnavailableError, UnknownNameError

MARKER = "ects-wbc-peer.json"
"""File written in a peer's venv once its install has been checked; holds the versions."""


@dataclass(frozen=True)
class PeerSpec:
    """How to install and run one peer library.

    Attributes:
        name: Peer name (``"placo"``, ``"tsid"``).
        label: Human-readable name with version.
        packages: The pip requirements, pinned.
        pip_args: Extra ``pip install`` arguments.
        check: Python statement that must run in the venv after the install.
        script: The case script in this package, or None if there is none yet.
        note: What to expect from the install (shown by the set-up command).
    """

    name: str
    label: str
    packages: tuple[str, ...]
    pip_args: tuple[str, ...] = ()
    check: str = ""
    script: str | None = None
    note: str = ""

    def setup_command(self) -> str:
        """The one-time set-up command for this peer."""
        return f"wbc bench --setup {self.name}"

    def pip_command(self) -> str:
        """The pip command that :func:`setup` runs inside the venv (for the docs and messages)."""
        return " ".join(("pip install", *self.packages, *self.pip_args))


PEERS: dict[str, PeerSpec] = {
    "placo": PeerSpec(
        name="placo",
        label="PlaCo 0.10.2 (pinocchio 3.8.0)",
        packages=("placo==0.10.2", "pin==3.8.0"),
        check="import placo, pinocchio; placo.DynamicsSolver",
        script="placo_case.py",
        note="downloads wheels from PyPI (about 150 MB), a minute or two",
    ),
    "tsid": PeerSpec(
        name="tsid",
        label="TSID 1.10.0 (pinocchio 4.0.0)",
        packages=("pin==4.0.0", "libpinocchio==4.0.0", "tsid==1.10.0", "libtsid==1.10.0"),
        pip_args=("--no-cache-dir",),
        # Building a RobotWrapper catches a libtsid compiled against another pinocchio: it
        # corrupts the heap and aborts there (seen here with the pins below, 2026-12).
        check=(
            "import pinocchio as pin, tsid; tsid.RobotWrapper(pin.buildSampleModelHumanoid(), "
            "tsid.RootJointType.FLOATING_BASE_SYSTEM, False)"
        ),
        script="tsid_case.py",
        note="libtsid has no wheel: pip compiles it from source (about 11 min on 2 cores)",
    ),
}

# Benchmark case name -> example-robot-data URDF (relative to .../example-robot-data/robots) and
# the ``robots.load`` name whose standing configuration the peer starts from.
CASE_ROBOTS: dict[str, tuple[str, str]] = {
    "talos-standing-hands": ("talos", "talos_data/robots/talos_reduced.urdf"),
    "g1-standing-hands": ("g1", "g1_description/urdf/g1_29dof_rev_1_0.urdf"),
}


def peers_root() -> Path:
    """Folder holding the peers' virtual environments (``$ECTS_WBC_PEERS_DIR`` overrides it)."""
    env = os.environ.get("ECTS_WBC_PEERS_DIR")
    return Path(env) if env else Path.home() / ".cache" / "ects-wbc" / "peers"


def spec(name: str) -> PeerSpec:
    """The :class:`PeerSpec` of a peer.

    Raises:
        UnknownNameError: Not a known peer.
    """
    try:
        return PEERS[name]
    except KeyError:
        raise UnknownNameError("peer", name, PEERS) from None


def venv_dir(name: str) -> Path:
    """The virtual environment folder of a peer (it may not exist)."""
    return peers_root() / spec(name).name


peer_dir = venv_dir


def venv_python(venv: Path) -> Path:
    """The Python interpreter of a virtual environment (POSIX or Windows layout)."""
    posix = venv / "bin" / "python"
    return posix if posix.exists() or os.name != "nt" else venv / "Scripts" / "python.exe"


def not_set_up_message(name: str, reason: str) -> str:
    """The message of a :class:`PeerUnavailableError`: what is wrong and how to set it up."""
    s = spec(name)
    return (
        f"{s.label} is not available: {reason}. Set it up once with `{s.setup_command()}` "
        f"(creates the virtual environment {venv_dir(name)} and runs `{s.pip_command()}` in it; "
        f"{s.note})."
    )


def setup_failed_message(name: str, reason: str) -> str:
    """The message of a :class:`PeerUnavailableError` raised by :func:`setup` itself."""
    s = spec(name)
    return (
        f"setting up {s.label} in {venv_dir(name)} failed: {reason} (the command was "
        f"`{s.pip_command()}`; {s.note}). Fix the cause and re-run `{s.setup_command()}`, or "
        f"delete {venv_dir(name)} to start afresh."
    )


def peer_python(name: str) -> Path:
    """The checked Python of a peer's venv.

    Raises:
        PeerUnavailableError: The venv does not exist or its install was never completed.
    """
    venv = venv_dir(name)
    python = venv_python(venv)
    if not python.exists():
        raise PeerUnavailableError(not_set_up_message(name, f"no virtual environment at {venv}"))
    if not (venv / MARKER).is_file():
        raise PeerUnavailableError(
            not_set_up_message(name, f"the install in {venv} did not complete (no {MARKER})")
        )
    return python


def status(name: str) -> dict[str, Any]:
    """Whether a peer is set up: ``{"name", "ready", "venv", "versions" or "reason"}``."""
    try:
        peer_python(name)
    except PeerUnavailableError as exc:
        return {"name": name, "ready": False, "venv": str(venv_dir(name)), "reason": str(exc)}
    try:
        info = json.loads((venv_dir(name) / MARKER).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        info = {}
    return {"name": name, "ready": True, "venv": str(venv_dir(name)), "versions": info}


def _run(
    cmd: list[str],
    what: str,
    name: str,
    quiet: bool,
    timeout: float | None,
    env: dict[str, str] | None = None,
) -> str:
    if not quiet:
        print("+", " ".join(cmd), file=sys.stderr, flush=True)
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, check=False, env=env
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise PeerUnavailableError(setup_failed_message(name, f"{what} failed: {exc}")) from exc
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise PeerUnavailableError(
            setup_failed_message(name, f"{what} exited with status {proc.returncode}") + "\n" + tail
        )
    return proc.stdout


def setup(
    name: str,
    python: str | None = None,
    quiet: bool = False,
    timeout: float | None = 3600.0,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Create (or complete) a peer's virtual environment and install the peer in it.

    Idempotent: an existing venv is reused and pip only installs what is missing. The install is
    checked by importing the library in the venv; then the marker file with the versions is
    written and :func:`run_peer` accepts the venv.

    Args:
        name: Peer name, a key of :data:`PEERS`.
        python: Interpreter that creates the venv (default: the one running this code).
        quiet: Do not echo the commands on stderr.
        timeout: Seconds allowed for each command (TSID's source build takes ~11 min).
        jobs: Parallel compile jobs for a source build (sets ``CMAKE_BUILD_PARALLEL_LEVEL``,
            ``CMEEL_JOBS`` and ``MAKEFLAGS``); None leaves the build system's default.

    Returns:
        :func:`status` of the peer after the install.

    Raises:
        UnknownNameError: Not a known peer.
        PeerUnavailableError: Creating the venv, the install or the import check failed (the
            message ends with the last lines of the command's output).
    """
    s = spec(name)
    venv = venv_dir(name)
    (venv / MARKER).unlink(missing_ok=True)
    if not venv_python(venv).exists():
        venv.parent.mkdir(parents=True, exist_ok=True)
        _run(
            [python or sys.executable, "-m", "venv", str(venv)],
            "python -m venv",
            name,
            quiet,
            timeout,
        )
    py = str(venv_python(venv))
    pip = [py, "-m", "pip", "install", "--disable-pip-version-check", *s.packages, *s.pip_args]
    env = dict(os.environ)
    if jobs is not None:
        n = str(int(jobs))
        env |= {"CMAKE_BUILD_PARALLEL_LEVEL": n, "CMEEL_JOBS": n, "MAKEFLAGS": f"-j{n}"}
    _run(pip, "pip install", name, quiet, timeout, env)
    probe = (
        f"{s.check}\nimport importlib.metadata as m, json, platform\n"
        f"print(json.dumps({{d: m.version(d) for d in {[p.split('==')[0] for p in s.packages]!r}}}"
        " | {'python': platform.python_version()}))"
    )
    out = _run([py, "-c", probe], "the import check", name, quiet, timeout)
    versions = json.loads(out.strip().splitlines()[-1])
    (venv / MARKER).write_text(json.dumps(versions) + "\n", encoding="utf-8")
    return status(name)


def setup_peer(name: str, **kwargs: Any) -> dict[str, Any]:
    """Same as :func:`setup` (the name ``wbc bench --setup`` calls)."""
    return setup(name, **kwargs)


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


def supports(name: str, case: str) -> bool:
    """Whether peer ``name`` has a version of benchmark case ``case`` (set up or not).

    Raises:
        UnknownNameError: Not a known peer.
    """
    return spec(name).script is not None and case in CASE_ROBOTS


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
    if case not in CASE_ROBOTS:
        raise UnknownNameError("peer case", case, CASE_ROBOTS)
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
    robot_name = CASE_ROBOTS[case][0] if case in CASE_ROBOTS else None
    if robot_name is None:
        raise UnknownNameError("peer case", case, CASE_ROBOTS)
    with tempfile.TemporaryDirectory(prefix="wbc-peer-") as tmp:
        state_file = os.path.join(tmp, "state.json")
        with open(state_file, "w", encoding="utf-8") as fh:
            json.dump(standing_state(robot_name), fh)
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
