"""Private helpers shared by the package: pytree dataclasses, small linear algebra, batching, the version.
"""
