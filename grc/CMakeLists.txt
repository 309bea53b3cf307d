# Every GRC block description in this folder is installed.
file(GLOB GYROCOPTER_GRC_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.block.yml)
install(FILES ${GYROCOPTER_GRC_FILES} DESTINATION share/gnuradio/grc/blocks)
