"""Setting up the peers: one virtual environment per library, created once and checked.

PlaCo 0.10.2 needs pinocchio 3.8 and TSID 1.10.0 needs exactly pinocchio 4.0.0, while we run on
4.1, so each peer lives in a virtual environment under ``~/.cache/ects-wbc/peers/NAME`` (or
``$ECTS_WBC_PEERS_DIR/NAME``). :func:`setup` creates it once (``wbc bench --setup placo``);
:mod:`wbc.app.peers.venv` runs the case scripts there.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wbc.errors import PeerUnavailableError, UnknownNameError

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
        extra_cases: Benchmark cases its script runs beyond the standing ones (a case with
            bounded joint torques needs the peer's per-joint torque limits).
    """

    name: str
    label: str
    packages: tuple[str, ...]
    pip_args: tuple[str, ...] = ()
    check: str = ""
    script: str | None = None
    note: str = ""
    extra_cases: tuple[str, ...] = ()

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
        extra_cases=("talos-torque-bound",),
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
    "talos-torque-bound": ("talos", "talos_data/robots/talos_reduced.urdf"),
}

#: The cases every peer script runs; a peer lists more in ``PeerSpec.extra_cases``.
STANDING_CASES = ("talos-standing-hands", "g1-standing-hands")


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
