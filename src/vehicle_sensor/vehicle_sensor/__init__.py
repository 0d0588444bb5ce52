"""Sensor models and drive recordings of an instrumented vehicle."""
