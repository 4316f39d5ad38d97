"""Continuous-time system identification (SRIVC, time-delay SRIVC) of step responses."""
