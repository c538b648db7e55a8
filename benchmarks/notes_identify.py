"""The prose of BENCHMARKS.md's identification section (``benchmarks.report_identify``)."""

IDENTIFY = """\
(to be filled from the measured figures)
"""
