"""Simulated MotionStar chassis speaking the real protocol over TCP."""
