"""Matplotlib for files, not screens: one place that picks the non-interactive backend."""
from __future__ import annotations


def pyplot():
    """``matplotlib.pyplot`` drawing to files (Agg), whatever display the machine has."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
