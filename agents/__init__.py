"""Ego policies and learners for mixed-traffic."""
