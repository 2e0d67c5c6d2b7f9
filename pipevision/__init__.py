"""pipevision: stereo vision and task-priority control for underwater pipe grasping."""
