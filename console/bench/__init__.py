"""Benchmarks of the real control path (not timed tests): ``python -m console bench``."""
