"""The applications: process-bag, stream, detect, campaigns, the demo, and the Dask glue.

Each runs the library for one command (`pipevision/cli/` parses and calls one of them): they sit
above every other package (docs/architecture.md) and nothing but `cli/` imports them.
"""
