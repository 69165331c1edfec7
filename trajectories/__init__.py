"""Exciting trajectories for identification experiments (Fourier series, spline waypoints, toppra)."""
