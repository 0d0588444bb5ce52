"""Sensor models of the instrumented vehicle (accelerometer, position) and its node."""
