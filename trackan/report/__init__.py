"""Presentation: the self-contained HTML pages of one analysis (`page`), of a comparison
(`compare`) and of a batch's index. A page renders what it is given: it reads no log, imports
no controller and replays nothing."""

from trackan.report.page import build_index, build_report

__all__ = ["build_index", "build_report"]
