"""Other whole-body control libraries (PlaCo, TSID) for ``wbc bench --vs``.

``wbc.app.peers.venv`` sets each one up in its own virtual environment and runs its case script
there as a subprocess (``run_peer``); ``wbc.app.peers.placo_case`` is that script for PlaCo (it
does not import this package).
"""
