"""Writing results for people and programs: atomic files, run folders, progress, Markdown tables,
figures, the animation and interop formats.
"""
