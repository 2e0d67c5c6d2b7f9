"""The simulated vehicle-manipulator plant: vehicle, thrusters, arm, sensors, navigation, clock."""
