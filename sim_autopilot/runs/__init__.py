"""Runs of the sim: the decision schedule, the MAVLink runner, the in-process run, the
campaign over seeds and policies, its statistics and plots."""
