"""Analyses (no GNU Radio): the paper's CRLB rotation-speed study
(``crlb``), the Monte Carlo comparison of methods on the closed-loop engine
(``montecarlo``) and their reports (``report``). See docs/analysis.md.

Submodules are imported on use (``from gnuradio.gyrocopter.analysis import
crlb``), so importing the package costs nothing.
"""
