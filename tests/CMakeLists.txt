find_package(GTest REQUIRED)
include(GoogleTest)

# Each test's time limit. The sanitizer build runs the flight tests 40-60x slower than
# the release build: ClosedLoop.TheCascadeModelBeatsTheNominalMpcOverTheSameAttitudeLoop
# takes 6 s there and 278-333 s under ASan + UBSan on the CI's two cores (measured).
if(GPMPC_SANITIZERS)
  set(GPMPC_TEST_TIMEOUT 900)
else()
  set(GPMPC_TEST_TIMEOUT 300)
endif()

# gpmpc_add_test(name sources... LIBS libs...)
function(gpmpc_add_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE GPMPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             GPMPC_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gpmpc_set_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${GPMPC_TEST_TIMEOUT})
endfunction()

gpmpc_add_test(test_plant test_plant_model.cpp test_integrator.cpp test_small_vector_ops.cpp
               LIBS gpmpc_plant gpmpc_components SUNDIALS::cvode_static)
gpmpc_add_test(test_state test_state.cpp LIBS gpmpc_builtin)
gpmpc_add_test(test_components test_component.cpp test_master.cpp LIBS gpmpc_components)
gpmpc_add_test(test_scenarios test_scenario.cpp test_cli.cpp test_references.cpp
               LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin)
gpmpc_add_test(test_gp test_gp.cpp test_training.cpp test_sparse_gp.cpp test_linear_mean.cpp LIBS gpmpc_gp)
gpmpc_add_test(test_mpc test_mpc.cpp LIBS gpmpc_mpc)
gpmpc_add_test(test_study test_study.cpp LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin)
find_package(ZLIB REQUIRED)
gpmpc_add_test(test_plot test_plot.cpp LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin ZLIB::ZLIB)
gpmpc_add_test(test_mpc_controllers test_mpc_controllers.cpp LIBS gpmpc_builtin gpmpc_components)
gpmpc_add_test(test_gp_commands test_gp_commands.cpp test_evaluate.cpp LIBS gpmpc_gp_cli gpmpc_builtin)
gpmpc_add_test(test_kernels test_kernels.cpp LIBS gpmpc_gp)
gpmpc_add_test(test_output_files test_output_files.cpp LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin)
target_compile_definitions(test_output_files PRIVATE GPMPC_EXECUTABLE="$<TARGET_FILE:gpmpc>")
gpmpc_add_test(test_strict_input test_strict_input.cpp LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin)
add_dependencies(test_output_files gpmpc)

# A study under MPI gives the files of one process, byte for byte (CI runs as root, which
# Open MPI refuses unless told). Under the asan preset this test alone runs without leak
# detection: Open MPI leaves allocations at MPI_Finalize inside its plugins, which
# LeakSanitizer cannot name (so no suppression matches them). The study code itself is
# leak-checked in-process by test_study. Address and UB checks stay on.
if(GPMPC_WITH_MPI AND MPIEXEC_EXECUTABLE)
  add_test(NAME Study.UnderMpiWritesWhatOneProcessWrites
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/mpi_study.sh ${MPIEXEC_EXECUTABLE} $<TARGET_FILE:gpmpc>
                   ${CMAKE_CURRENT_SOURCE_DIR}/data/scenarios)
  set_tests_properties(Study.UnderMpiWritesWhatOneProcessWrites PROPERTIES TIMEOUT ${GPMPC_TEST_TIMEOUT}
                       ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;ASAN_OPTIONS=detect_leaks=0:abort_on_error=1")
endif()

# The kernel variants must share no code: apart from the C++ personality pointer, every
# weak (COMDAT) symbol of a variant's object must live in that variant's own namespaces,
# or the linker could hand AVX-512 code to a baseline caller.
foreach(variant IN ITEMS baseline v3 v4)
  add_test(NAME KernelVariantIsIsolated.${variant}
           COMMAND sh -c "nm -C --defined-only '$<TARGET_OBJECTS:gpmpc_gp_kernels>' 2>/dev/null >/dev/null; \
objects='$<JOIN:$<TARGET_OBJECTS:gpmpc_gp_kernels>, >'; \
for o in $objects; do case $o in *kernels_${variant}.cpp.o) f=$o;; esac; done; \
test -n \"$f\" || { echo 'object not found'; exit 1; }; \
leaks=$(nm -C --defined-only \"$f\" | grep -E ' [WVu] ' | grep -v -e 'GpmpcEigen_${variant}' -e 'gpmpc::gp::kernels::${variant}' -e 'DW.ref.__gxx_personality_v0'); \
if [ -n \"$leaks\" ]; then echo \"$leaks\"; exit 1; fi; echo 'isolated'")
endforeach()

# --- FMU export and import ---------------------------------------------------------------
# Test FMU binaries: the built-in types plus failing_step and resource_reader.
add_library(gpmpc_test_fmu_types STATIC fmu/test_fmu_types.cpp)
target_link_libraries(gpmpc_test_fmu_types PUBLIC gpmpc_builtin_core gpmpc_fmi_core)
gpmpc_set_warnings(gpmpc_test_fmu_types)
gpmpc_add_fmu_binaries(gpmpc_test gpmpc_test_fmu_types ${CMAKE_CURRENT_BINARY_DIR}/fmu)
add_library(gpmpc_test_missing_symbols SHARED fmu/missing_symbols.cpp)
set_target_properties(gpmpc_test_missing_symbols PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY
                      ${CMAKE_CURRENT_BINARY_DIR}/fmu)

gpmpc_add_test(test_fmu test_fmu.cpp test_fmu_c_api.cpp test_fmu_bad.cpp test_ssp.cpp
               LIBS gpmpc_cli gpmpc_gp_cli gpmpc_builtin gpmpc_test_fmu_types PkgConfig::LIBZIP ${CMAKE_DL_LIBS})
add_dependencies(test_fmu gpmpc_fmi2 gpmpc_fmi3 gpmpc_mpc_fmi2 gpmpc_mpc_fmi3 gpmpc_test_fmi2 gpmpc_test_fmi3 gpmpc_test_missing_symbols)
if(GPMPC_SANITIZERS)
  set(sanitized 1)
else()
  set(sanitized 0)
endif()
target_compile_definitions(test_fmu PRIVATE
  GPMPC_FMU_DIR="${PROJECT_BINARY_DIR}/fmu"
  GPMPC_TEST_FMU_DIR="${CMAKE_CURRENT_BINARY_DIR}/fmu"
  GPMPC_CMAKE_COMMAND="${CMAKE_COMMAND}"
  GPMPC_SANITIZED=${sanitized})
add_library(gpmpc_test_foreign_fmi2 SHARED fmu/foreign_fmi2.cpp)
target_include_directories(gpmpc_test_foreign_fmi2 PRIVATE ${PROJECT_SOURCE_DIR})
set_target_properties(gpmpc_test_foreign_fmi2 PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY
                      ${CMAKE_CURRENT_BINARY_DIR}/fmu)
add_dependencies(test_fmu gpmpc_test_foreign_fmi2)
add_library(gpmpc_test_foreign_fmi3 SHARED fmu/foreign_fmi3.cpp)
target_include_directories(gpmpc_test_foreign_fmi3 PRIVATE ${PROJECT_SOURCE_DIR})
set_target_properties(gpmpc_test_foreign_fmi3 PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY
                      ${CMAKE_CURRENT_BINARY_DIR}/fmu)
add_dependencies(test_fmu gpmpc_test_foreign_fmi3)
