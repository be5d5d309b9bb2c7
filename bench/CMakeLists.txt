find_package(benchmark REQUIRED)

add_executable(bench_cosim bench_cosim.cpp)
target_link_libraries(bench_cosim PRIVATE gpmpc_builtin gpmpc_components benchmark::benchmark_main)
target_compile_definitions(bench_cosim PRIVATE GPMPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               GPMPC_FMU_DIR="${PROJECT_BINARY_DIR}/fmu")
add_dependencies(bench_cosim gpmpc_fmi2 gpmpc_fmi3)
gpmpc_set_warnings(bench_cosim)
# The FMU-with-many-variables case drives the tests' hand-written FMI 2 binary.
if(TARGET gpmpc_test_foreign_fmi2)
  target_link_libraries(bench_cosim PRIVATE PkgConfig::LIBZIP)
  target_compile_definitions(bench_cosim PRIVATE GPMPC_FOREIGN_FMI2="$<TARGET_FILE:gpmpc_test_foreign_fmi2>")
  add_dependencies(bench_cosim gpmpc_test_foreign_fmi2)
endif()

add_executable(bench_gp bench_gp.cpp)
target_link_libraries(bench_gp PRIVATE gpmpc_gp gpmpc_builtin gpmpc_components benchmark::benchmark_main)
target_compile_definitions(bench_gp PRIVATE GPMPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gpmpc_set_warnings(bench_gp)

add_executable(bench_mpc bench_mpc.cpp)
target_link_libraries(bench_mpc PRIVATE gpmpc_mpc gpmpc_gp gpmpc_components benchmark::benchmark_main)
target_compile_definitions(bench_mpc PRIVATE GPMPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gpmpc_set_warnings(bench_mpc)

add_executable(bench_study bench_study.cpp)
target_link_libraries(bench_study PRIVATE gpmpc_cli gpmpc_builtin benchmark::benchmark_main)
target_compile_definitions(bench_study PRIVATE GPMPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gpmpc_set_warnings(bench_study)
