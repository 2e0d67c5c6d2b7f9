"""3D pose: cylinder axis from tangent planes, gravity-aligned pipe frames, pose trackers."""
