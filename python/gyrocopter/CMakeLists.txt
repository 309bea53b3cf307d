# Python package gnuradio.gyrocopter.
#
# The pure-Python parts (algorithms, simulator, blocks, CLI) and the web map's
# page (.html, .js, .css) are installed as
# a directory tree, so adding a module needs no edit here.  Every
# qa_*.py file is registered with GR_ADD_TEST and runs under ctest against
# the build tree (build/test_modules), as gr_modtool sets it up.

include(GrPython)
if(NOT PYTHONINTERP_FOUND)
    return()
endif()

add_subdirectory(bindings)

install(
    DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/
    DESTINATION ${GR_PYTHON_DIR}/gnuradio/gyrocopter
    FILES_MATCHING
    PATTERN "*.py"
    PATTERN "*.csv"
    PATTERN "*.yaml"
    PATTERN "*.md"
    PATTERN "*.html"
    PATTERN "*.js"
    PATTERN "*.css"
    PATTERN "__pycache__" EXCLUDE
    PATTERN "bindings" EXCLUDE
    PATTERN "qa_*.py" EXCLUDE
)

include(GrTest)

set(GR_TEST_TARGET_DEPS gnuradio-gyrocopter)

add_custom_target(
  copy_module_for_tests ALL
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${CMAKE_CURRENT_SOURCE_DIR}
          ${PROJECT_BINARY_DIR}/test_modules/gnuradio/gyrocopter/
)

file(GLOB GYROCOPTER_QA_FILES RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/qa_*.py)
foreach(qa_file ${GYROCOPTER_QA_FILES})
    get_filename_component(qa_name ${qa_file} NAME_WE)
    GR_ADD_TEST(${qa_name} ${PYTHON_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/${qa_file})
endforeach()
