"""Benchmarks and soak tests that need the source checkout (cargo, the crate): run from the
checkout's root as ``python -m benches.throughput``, ``benches.numba_loop``, ``benches.soak``."""
