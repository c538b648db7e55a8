"""The prose of BENCHMARKS.md's scale section (``benchmarks.report_scale``)."""

SCALE = """\
(placeholder)"""
