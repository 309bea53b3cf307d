find_package(PkgConfig)

PKG_CHECK_MODULES(PC_GR_GYROCOPTER gnuradio-gyrocopter)

FIND_PATH(
    GR_GYROCOPTER_INCLUDE_DIRS
    NAMES gnuradio/gyrocopter/api.h
    HINTS $ENV{GYROCOPTER_DIR}/include
        ${PC_GYROCOPTER_INCLUDEDIR}
    PATHS ${CMAKE_INSTALL_PREFIX}/include
          /usr/local/include
          /usr/include
)

FIND_LIBRARY(
    GR_GYROCOPTER_LIBRARIES
    NAMES gnuradio-gyrocopter
    HINTS $ENV{GYROCOPTER_DIR}/lib
        ${PC_GYROCOPTER_LIBDIR}
    PATHS ${CMAKE_INSTALL_PREFIX}/lib
          ${CMAKE_INSTALL_PREFIX}/lib64
          /usr/local/lib
          /usr/local/lib64
          /usr/lib
          /usr/lib64
          )

include("${CMAKE_CURRENT_LIST_DIR}/gnuradio-gyrocopterTarget.cmake")

INCLUDE(FindPackageHandleStandardArgs)
FIND_PACKAGE_HANDLE_STANDARD_ARGS(GR_GYROCOPTER DEFAULT_MSG GR_GYROCOPTER_LIBRARIES GR_GYROCOPTER_INCLUDE_DIRS)
MARK_AS_ADVANCED(GR_GYROCOPTER_LIBRARIES GR_GYROCOPTER_INCLUDE_DIRS)
