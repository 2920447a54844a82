"""Posterior reports: a self-contained HTML page per fit, with embedded figures."""

from .html import render, write_report

__all__ = ["render", "write_report"]
