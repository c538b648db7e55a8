"""Benchmark suite of furuta-jax (issue 5): ``python -m benchmarks.run``.

Not part of the test run. ``numpy_ref`` and ``numba_ref`` are independent
implementations of the same closed loop, used as speed and accuracy references.
"""
