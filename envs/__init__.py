"""Gymnasium environments (issue 6)."""
