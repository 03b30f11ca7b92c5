"""Turning results into tables and figures."""
