"""The applications: process-bag, stream, detect, campaigns, the demo, and the Dask glue.

Each runs the library for one command (`pipevision/cli/` parses and calls one of them). They sit
above every other package (docs/architecture.md, "The layers"): only `cli/` and the public
names of `pipevision/__init__.py` (`run_campaign`) import them.
"""
