file(GLOB DANGERMAP_KERNELS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
dangermap_add_library(kernels
  SOURCES ${DANGERMAP_KERNELS_SOURCES}
  PUBLIC_DEPS Eigen3::Eigen
  PRIVATE_DEPS embree TBB::tbb)
# Hot loops: full optimisation and vectorisation in every build type but Debug.
target_compile_options(dangermap_kernels PRIVATE $<$<NOT:$<CONFIG:Debug>>:-O3>)
# No contraction of a product and a sum into an FMA: the AVX-512 targets enable FMA, and the
# SIMD paths promise the scalar references' results bit for bit.
target_compile_options(dangermap_kernels PRIVATE -ffp-contract=off)
