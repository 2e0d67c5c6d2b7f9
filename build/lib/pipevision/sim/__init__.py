"""Simulation: synthetic stereo renderer and the vehicle-manipulator plant."""
