"""Earlier import paths of modules that now live in subpackages, kept working.

``import wbc.gauss_solver`` (and ``from wbc.qp_solver import QPSolver``, …) give the module at its
present place, the very same module object, so a user's code written against the flat layout keeps
running. The modules are imported only when asked for: importing :mod:`wbc` loads no application or
simulation code.
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

#: Earlier module path → present module path.
MOVED: dict[str, str] = {
    "wbc.gauss_solver": "wbc.solvers.gauss",
    "wbc.level_solve": "wbc.solvers.linalg",
    "wbc.limits": "wbc.solvers.limits",
    "wbc.qp_solver": "wbc.solvers.qp.solver",
    "wbc.qp_backends": "wbc.solvers.qp.backends",
    "wbc.simulation": "wbc.sim",
    "wbc.mujoco_model": "wbc.sim.mujoco_model",
    "wbc.mujoco_sim": "wbc.sim.mujoco_loop",
    "wbc.contact_stats": "wbc.sim.contact_stats",
    "wbc.cli": "wbc.app.cli",
    "wbc.runner": "wbc.app.runner",
    "wbc.bench": "wbc.app.bench",
    "wbc.run_record": "wbc.app.recorder",
    "wbc.run_plots": "wbc.app.plots",
    "wbc.static_viewer": "wbc.app.viewer",
    "wbc.peers": "wbc.app.peers",
    "wbc.peers.venv": "wbc.app.peers.venv",
    "wbc.peers.case_common": "wbc.app.peers.case_common",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an earlier path in :data:`MOVED` and loads it as the module at its present path."""

    def find_spec(self, fullname: str, path: object = None, target: object = None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return importlib.import_module(MOVED[spec.name])

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the present module was executed when it was imported."""


def install() -> None:
    """Put the alias finder first on ``sys.meta_path`` (once): before the path finder, which would
    otherwise load a second copy of a moved submodule through its aliased parent package."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())
