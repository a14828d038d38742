"""Figures for papers (figures.py)."""
