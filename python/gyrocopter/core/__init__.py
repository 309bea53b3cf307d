"""Algorithms shared by every part of gr-gyrocopter.

Nothing in this subpackage imports GNU Radio: the blocks, the simulator, the
benchmarks and the tests all call the same functions.
"""
