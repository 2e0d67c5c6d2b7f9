"""The I/O edges: bags, result files, pose streaming, rerun logging and frame sources."""
