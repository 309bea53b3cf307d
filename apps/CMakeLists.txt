include(GrPython)
GR_PYTHON_INSTALL(
    PROGRAMS gyrocopter
    DESTINATION bin
)
