"""mctopp comparisons: the command line, the harness, benchmarks and figures.

Nothing here runs at import time; plotting modules import matplotlib lazily.
"""
