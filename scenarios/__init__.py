"""Scenarios: sessions that combine the simulator and the estimators, and their scores (scenarios.metrics)."""
