"""Optimal-control problems of the gait stages."""
