"""Figures and (later) LaTeX tables generated from problems, arcs and analyses."""

from .figures import plot_arc

__all__ = ["plot_arc"]
