"""ZeroMQ: the message contract (messages), pose streaming (poses) and stereo frames (frames)."""
