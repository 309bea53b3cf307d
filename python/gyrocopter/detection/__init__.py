"""Detection theory and synthetic test signals for the OOK pulse detector.

No GNU Radio import: the QA tests, the benchmark and the docs share these.
"""
