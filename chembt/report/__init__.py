"""Run reports: one self-contained report.html per run record, one per campaign (a folder of records).

``write_report(path)`` writes it (a run record, or a folder of them); ``render_run`` and
``render_campaign`` return the page's text. Derived from the record's files only
(:mod:`chembt.report.derive`).
"""

from chembt.report.derive import Run, load_run
from chembt.report.page import REPORT_NAME, render_campaign, render_run, write_report

__all__ = ["REPORT_NAME", "Run", "load_run", "render_campaign", "render_run", "write_report"]
