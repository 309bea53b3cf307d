"""Test fixtures shared by the QA tests, the pytest suite and the
benchmarks: synthetic pulse dicts (``pulses``), synthetic OOK pulses in IQ
(``iq_pulses``) and a helper that runs the C++ detector over samples in
memory (``detect_flowgraph``, GNU Radio). Nothing in the product imports
this package.
"""
