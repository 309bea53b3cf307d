"""The module's version, as CMakeLists.txt sets it (VERSION_MAJOR.API.ABI;
tests/test_recordings_sigmf_extension.py checks that the two agree). It is
recorded in every file the module writes (SigMF ``core:recorder``)."""
__version__ = "1.0.0"
