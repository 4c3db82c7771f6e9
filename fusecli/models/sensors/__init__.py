"""Sensor models: inertial (accelerometer, gyroscope, magnetometer), wheels, GNSS."""
