"""The vision pipeline, in the order data flows through it.

`frame` (a stereo pair and what comes with it) -> `image` (colour restoration, HSV ROI, arm
mask, the 2D detector) -> `edges` (edge profiles, limb and terminal lines, line trackers) ->
`pose` (cylinder axis from tangent planes, pipe frames, pose trackers) -> `pipeline` (the
stages composed, timed, with the stage that failed).
"""
