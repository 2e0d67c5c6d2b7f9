"""The edge stage: edge profiles and kernels, limb and terminal lines, line trackers.

`find.find_pipe_lines` is its entry point; `types` holds the lines it returns.
"""
