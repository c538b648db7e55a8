"""Benchmark suites of furuta-jax: ``python -m benchmarks.latency`` (how long a user waits, before
and after), ``python -m benchmarks.run`` (throughput and accuracy); ``python -m benchmarks.report``
writes BENCHMARKS.md from their stored results.

Not part of the test run. ``numpy_ref``, ``numba_ref`` and ``c_ref`` (a C program,
``c_ref/furuta_ref.c``) are independent implementations of the same closed loop, used as
speed and accuracy references.
"""
