"""Benchmark suite of furuta-jax (issue 5): ``python -m benchmarks.run``.

Not part of the test run. ``numpy_ref``, ``numba_ref`` and ``c_ref`` (a C program,
``c_ref/furuta_ref.c``) are independent implementations of the same closed loop, used as
speed and accuracy references.
"""
