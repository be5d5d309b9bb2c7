# gpmpc_controllers: reference generators and controllers.
add_library(gpmpc_controllers STATIC
  position_reference.cpp
  lorenz_reference.cpp
  baseline_controllers.cpp)
target_link_libraries(gpmpc_controllers PUBLIC gpmpc_core gpmpc_plant)
gpmpc_set_warnings(gpmpc_controllers)

# gpmpc_mpc_controllers: the GP-MPC and nominal-MPC components over controllers/mpc
# (no XML library: the model reader is supplied by whoever registers them).
add_library(gpmpc_mpc_controllers STATIC mpc_controller.cpp mpc_components.cpp)
target_link_libraries(gpmpc_mpc_controllers PUBLIC gpmpc_mpc gpmpc_core gpmpc_plant)
gpmpc_set_warnings(gpmpc_mpc_controllers)

# gpmpc_builtin_core: the registry of the types the FMU binaries carry;
# gpmpc_builtin: every shipped type.
add_library(gpmpc_builtin_core STATIC builtin_components.cpp)
target_link_libraries(gpmpc_builtin_core PUBLIC gpmpc_controllers gpmpc_plant gpmpc_core)
gpmpc_set_warnings(gpmpc_builtin_core)
add_library(gpmpc_builtin STATIC all_components.cpp)
target_link_libraries(gpmpc_builtin PUBLIC gpmpc_builtin_core gpmpc_mpc_controllers gpmpc_gp)
gpmpc_set_warnings(gpmpc_builtin)

# The FMU binaries of the exportable types, next to the gpmpc executable (build/fmu/).
add_library(gpmpc_fmu_types STATIC fmu_types.cpp)
target_link_libraries(gpmpc_fmu_types PUBLIC gpmpc_builtin_core gpmpc_fmi_core)
gpmpc_set_warnings(gpmpc_fmu_types)
gpmpc_add_fmu_binaries(gpmpc gpmpc_fmu_types ${PROJECT_BINARY_DIR}/fmu)
# ... and of the MPC controllers, which need NLopt: Debian has no static archive of it,
# so these FMUs carry libnlopt.so.0 beside their binary (RUNPATH $ORIGIN).
add_library(gpmpc_fmu_mpc_types STATIC fmu_mpc_types.cpp)
target_link_libraries(gpmpc_fmu_mpc_types PUBLIC gpmpc_builtin_core gpmpc_mpc_controllers gpmpc_fmi_core)
gpmpc_set_warnings(gpmpc_fmu_mpc_types)
gpmpc_add_fmu_binaries(gpmpc_mpc gpmpc_fmu_mpc_types ${PROJECT_BINARY_DIR}/fmu SHIP NLopt::nlopt)

# The GP hot kernels, compiled once per instruction set with Eigen renamed into a
# namespace of each variant's own (so no instantiation is shared between variants),
# and chosen at run time (kernels/kernels.hpp).
set(GPMPC_KERNEL_MARCH_baseline x86-64)
set(GPMPC_KERNEL_MARCH_v3 x86-64-v3)
set(GPMPC_KERNEL_MARCH_v4 x86-64-v4)
add_library(gpmpc_gp_kernels OBJECT gp/kernels/dispatch.cpp)
foreach(name IN ITEMS baseline v3 v4)
  set(flag -march=${GPMPC_KERNEL_MARCH_${name}})
  set(source gp/kernels/kernels_${name}.cpp)
  target_sources(gpmpc_gp_kernels PRIVATE ${source})
  set(options ${flag} -DEigen=GpmpcEigen_${name})
  if(GPMPC_SANITIZERS)
    # The sanitizer preset builds at -O1. The kernels' panel walks are most of a
    # sanitized flight (point_moments: 78 % of the 380 s cascade test); at -O2 that test
    # takes 318 s. They stay instrumented.
    list(APPEND options -O2)
  endif()
  if(name STREQUAL "v4")
    # GCC 12 warns inside its own avx512fintrin.h, whose _mm512_undefined_* helpers
    # initialise a variable from itself on purpose, when Eigen's AVX-512 packets are
    # inlined (GCC bug 105593, a false positive; -Wuninitialized at -O1,
    # -Wmaybe-uninitialized above). Only for this file.
    list(APPEND options -Wno-maybe-uninitialized -Wno-uninitialized)
  endif()
  set_source_files_properties(${source} PROPERTIES COMPILE_OPTIONS "${options}")
endforeach()
target_link_libraries(gpmpc_gp_kernels PRIVATE Eigen3::Eigen)
target_include_directories(gpmpc_gp_kernels PRIVATE ${PROJECT_SOURCE_DIR})
gpmpc_set_warnings(gpmpc_gp_kernels)

# gpmpc_gp_core: Gaussian-process models, training and uncertainty propagation, and
# the model file's text form (no FMI notions, no XML library: FMU binaries carry it).
add_library(gpmpc_gp_core STATIC
  $<TARGET_OBJECTS:gpmpc_gp_kernels>
  gp/gaussian_process.cpp
  gp/sparse.cpp
  gp/training.cpp
  gp/moment_matching.cpp
  gp/gp_model.cpp
  gp/evaluation.cpp
  gp/model_text.cpp)
target_link_libraries(gpmpc_gp_core PUBLIC gpmpc_core Eigen3::Eigen PRIVATE NLopt::nlopt)
gpmpc_set_warnings(gpmpc_gp_core)
# gpmpc_gp: the above plus the XML model file.
add_library(gpmpc_gp STATIC gp/model_file.cpp)
target_link_libraries(gpmpc_gp PUBLIC gpmpc_gp_core gpmpc_components PRIVATE LibXml2::LibXml2)
gpmpc_set_warnings(gpmpc_gp)

# gpmpc_mpc: the optimal-control core (horizon propagation, expected cost and its
# adjoint gradient, the solvers); plain C++ and Eigen, no component notions.
add_library(gpmpc_mpc STATIC
  mpc/step_model.cpp
  mpc/expected_cost.cpp
  mpc/solver.cpp
  mpc/nominal_model.cpp)
target_link_libraries(gpmpc_mpc PUBLIC gpmpc_gp_core gpmpc_plant PRIVATE NLopt::nlopt)
gpmpc_set_warnings(gpmpc_mpc)

# gpmpc_gp_cli: the train, predict and collect commands, a command-line adapter over
# the GP library (which stays free of command-line notions).
add_library(gpmpc_gp_cli STATIC cli/gp_commands.cpp)
target_link_libraries(gpmpc_gp_cli PUBLIC gpmpc_gp gpmpc_cli PRIVATE CLI11::CLI11)
gpmpc_set_warnings(gpmpc_gp_cli)
