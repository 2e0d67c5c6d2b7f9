"""ROS bags: reading stereo pairs (source, topics, stamps, signals, views), writing bags."""
