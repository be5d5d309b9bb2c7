# gpmpc_add_fmu_binaries(<prefix> <types-library> <output-directory> [SHIP <imported-library>...])
#
# Builds <prefix>_fmi2.so and <prefix>_fmi3.so: the FMI 2.0 and FMI 3.0 co-simulation
# binaries of every component type that <types-library> registers through
# gpmpc::fmi::register_fmu_types(). `gpmpc export` copies one into an FMU as
# binaries/<platform>/<modelIdentifier>.so. The binaries load on a machine that has only
# the FMU: the C++ runtime and SUNDIALS are linked statically, only the FMI symbols are
# exported (hidden visibility plus cmake/fmu_exports.map), and nothing but libc/libm is
# needed (tests/test_fmu.cpp checks this with ldd).
#
# SHIP names shared libraries (imported targets) that have no static archive: each is
# copied into <output-directory> under its SONAME, listed in <prefix>.libs, and found
# beside the binary through RUNPATH $ORIGIN; `gpmpc export` ships them in the FMU's
# binaries/<platform>/ next to the binary.
function(gpmpc_add_fmu_binaries prefix types_library output_directory)
  if(GPMPC_BUILD_FUZZERS)
    # The fuzz build (clang) needs no FMU binaries, and cannot link them: clang leaves
    # the sanitizer runtime out of shared libraries, which --no-undefined then refuses.
    return()
  endif()
  cmake_parse_arguments(PARSE_ARGV 3 arg "" "" "SHIP")
  set(manifest "")
  foreach(library IN LISTS arg_SHIP)
    string(APPEND manifest "$<TARGET_SONAME_FILE_NAME:${library}>\n")
  endforeach()
  file(GENERATE OUTPUT ${output_directory}/${prefix}.libs CONTENT "${manifest}")
  foreach(version IN ITEMS 2 3)
    set(target ${prefix}_fmi${version})
    add_library(${target} SHARED ${PROJECT_SOURCE_DIR}/components/fmi/fmi${version}_functions.cpp)
    target_link_libraries(${target} PRIVATE gpmpc_fmi_core ${types_library})
    set_target_properties(${target} PROPERTIES
      PREFIX ""
      LIBRARY_OUTPUT_DIRECTORY ${output_directory}
      CXX_VISIBILITY_PRESET hidden
      VISIBILITY_INLINES_HIDDEN ON
      LINK_DEPENDS ${PROJECT_SOURCE_DIR}/cmake/fmu_exports.map)
    target_link_options(${target} PRIVATE
      -Wl,--version-script=${PROJECT_SOURCE_DIR}/cmake/fmu_exports.map
      -Wl,--no-undefined -Wl,--as-needed)
    foreach(library IN LISTS arg_SHIP)
      target_link_libraries(${target} PRIVATE ${library})
      add_custom_command(TARGET ${target} POST_BUILD
        COMMAND ${CMAKE_COMMAND} -E copy_if_different $<TARGET_SONAME_FILE:${library}>
                ${output_directory}/$<TARGET_SONAME_FILE_NAME:${library}>
        VERBATIM)
    endforeach()
    if(arg_SHIP)
      set_target_properties(${target} PROPERTIES BUILD_RPATH "$ORIGIN" INSTALL_RPATH "$ORIGIN")
    endif()
    if(NOT GPMPC_SANITIZERS)
      # (The sanitizer runtimes need the shared C++ runtime.)
      target_link_options(${target} PRIVATE -static-libstdc++ -static-libgcc)
    endif()
    gpmpc_set_warnings(${target})
  endforeach()
endfunction()
