"""The two KKT engines of the QP twin's stage solves, for tests that compare them: a context
that switches :func:`wbc.solvers.qp.certificate.set_kkt_engine`, and the relative difference the
comparisons use."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from wbc.solvers.qp import certificate as cert_mod


@contextmanager
def engine(name: str) -> Iterator[None]:
    """Run the block with the KKT engine ``name`` (``"kernel"`` or ``"python"``)."""
    old = cert_mod.set_kkt_engine(name)
    try:
        yield
    finally:
        cert_mod.set_kkt_engine(old)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    """max |a − b| relative to max(1, max |b|)."""
    return float(np.abs(a - b).max(initial=0.0)) / max(1.0, float(np.abs(b).max(initial=0.0)))
