"""The `dronepaint` command line: one module per command (`*_cmd`), argument types and the exit
codes (`main`). The only place that prints for the user and exits.

May import every room; nothing imports it.
"""
