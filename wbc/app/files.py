"""Output files of the command line: checked before a run, written atomically, never clobbered.

Every file ``wbc`` writes (the run's JSON summary, PNG figure and HTML animation, the benchmark's
JSON and plot) goes through this module:

- :func:`check_output` runs before any work starts: it creates the folder, proves that a file
  can be created in it (a real probe, so that read-only or virtual file systems such as
  ``/proc`` are caught even for a superuser), and refuses an existing file unless overwriting
  was asked for. A run that would fail to save its results therefore fails at once.
- :func:`atomic_path` / :func:`write_text` write to a temporary file in the destination folder
  and rename it over the destination only once it is complete (``os.replace`` is atomic on one
  file system). A full disk or a crash leaves either the old file or none, never a truncated
  one, and no temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from wbc.errors import InvalidParameterError


def check_output(path: str | Path, *, overwrite: bool, what: str = "output") -> Path:
    """Check, before a run, that ``path`` can be written; create its folder.

    Args:
        path: The file to be written.
        overwrite: Whether an existing file may be replaced.
        what: How the message names the file (e.g. ``"--json"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InvalidParameterError: ``path`` is a folder, exists and ``overwrite`` is false, or its
            folder cannot be created or written.
    """
    out = Path(path)
    if out.is_dir():
        raise InvalidParameterError(f"{what} {str(out)!r} is a folder; give a file name")
    if out.exists() and not overwrite:
        raise InvalidParameterError(
            f"{what} {str(out)!r} exists; pass --overwrite to replace it, or choose another name"
        )
    check_folder(out.parent, what=what)
    return out


def check_folder(folder: str | Path, *, what: str = "output") -> Path:
    """Create ``folder`` (with its parents) and prove that a file can be created in it.

    Raises:
        InvalidParameterError: The folder cannot be created, or a probe file cannot be created
            in it (read-only, virtual or full file system, missing permission).
    """
    where = Path(folder)
    existing = where
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InvalidParameterError(
            f"{what}: {str(where)!r} is not a writable folder ({str(existing)!r} is a file)"
        )
    try:
        where.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wbc-probe-", dir=where)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise InvalidParameterError(
            f"{what}: {str(where)!r} is not a writable folder ({reason})"
        ) from exc
    return where


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed to ``path`` on success.

    The temporary file keeps ``path``'s suffix, so writers that infer the format from the name
    (``matplotlib``'s ``savefig``) work unchanged. If the body raises, the temporary file is
    removed and the exception propagates; ``path`` is left as it was.

    Yields:
        The temporary path (in the same folder, hence on the same file system).
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{out.name}.", suffix=f".tmp{out.suffix}", dir=out.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 → what a plain open() would give
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    out = Path(path)
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        flush_to_disk(handle)
    return out


def flush_to_disk(handle) -> None:
    """Push an open file's data to the disk (where a full disk shows up at the latest)."""
    handle.flush()
    os.fsync(handle.fileno())
