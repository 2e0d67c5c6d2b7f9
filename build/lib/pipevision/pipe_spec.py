"""The pipe the MARIS trials grasped (paper section VI, DESIGN.md section 5): one home for it.

Every default that means "the pipe" (the vision pipeline's known radius and length, the
renderer's scenes, the mission's trials) imports these; a different pipe is a config value.
"""

from __future__ import annotations

PIPE_RADIUS_M = 0.05  # outer radius [m] ("about 5 cm")
PIPE_LENGTH_M = 1.0  # end-cap centre to end-cap centre [m] ("about 1 m long")
