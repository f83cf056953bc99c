# The _msol extension (pybind11) and the pure-Python msol package around it, laid out in build/python/msol so
# that `PYTHONPATH=build/python python3 -c "import msol"` works from the build tree; and the pytest suites.
set(MSOL_PYTHON_DIR ${CMAKE_BINARY_DIR}/python)

pybind11_add_module(_msol MODULE NO_EXTRAS src/module.cpp src/envs.cpp src/train.cpp src/policy.cpp
                    src/gaussian_policy.cpp src/arrays.cpp)
target_link_libraries(_msol PRIVATE msol_core)
target_compile_options(_msol PRIVATE ${MSOL_WARNINGS})
set_target_properties(_msol PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${MSOL_PYTHON_DIR}/msol)

# The package's Python files are copied next to the extension (configure_file re-runs CMake when one changes).
file(GLOB MSOL_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/msol/*.py)
foreach(file ${MSOL_PY_FILES})
  get_filename_component(name ${file} NAME)
  configure_file(${file} ${MSOL_PYTHON_DIR}/msol/${name} COPYONLY)
endforeach()

if(MSOL_BUILD_TESTS)
  file(GLOB MSOL_PY_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
  foreach(file ${MSOL_PY_TESTS})
    get_filename_component(stem ${file} NAME_WE)
    string(REGEX REPLACE "^test_" "" stem ${stem})
    add_test(NAME python_${stem}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${file}
             WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python_${stem} PROPERTIES TIMEOUT 300 ENVIRONMENT
      "PYTHONPATH=${MSOL_PYTHON_DIR};MSOL_BINARY=$<TARGET_FILE:msol>;MSOL_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
  endforeach()
endif()
