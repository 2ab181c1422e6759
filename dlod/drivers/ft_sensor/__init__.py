"""Force/torque sensor over CAN: frame codec and the python-can driver."""
