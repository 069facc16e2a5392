"""The application around the library: the ``wbc`` command line, scenario runs and their records,
figures and the offline viewer, the benchmark, and the peer controllers it compares against."""
