# Copyright 2020 Free Software Foundation, Inc.
#
# This file is part of GNU Radio
#
# SPDX-License-Identifier: GPL-3.0-or-later
#

########################################################################
# Check if there is C++ code at all
########################################################################
if(NOT gyrocopter_sources)
    MESSAGE(STATUS "No C++ sources... skipping python bindings")
    return()
endif(NOT gyrocopter_sources)

########################################################################
# Check for pygccxml
########################################################################
GR_PYTHON_CHECK_MODULE_RAW(
    "pygccxml"
    "import pygccxml"
    PYGCCXML_FOUND
    )

include(GrPybind)

########################################################################
# Python Bindings
########################################################################

list(APPEND gyrocopter_python_files
    pulse_detector_python.cc python_bindings.cc)

GR_PYBIND_MAKE_OOT(gyrocopter
   ../../..
   gr::gyrocopter
   "${gyrocopter_python_files}")

# copy bindings extension for use in QA test module
add_custom_command(TARGET gyrocopter_python POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy $<TARGET_FILE:gyrocopter_python>
    ${PROJECT_BINARY_DIR}/test_modules/gnuradio/gyrocopter/
)

install(TARGETS gyrocopter_python DESTINATION ${GR_PYTHON_DIR}/gnuradio/gyrocopter COMPONENT pythonapi)
