# The compiled step kernel of cosim's master (cosim/step_kernel.py builds it on first use).
cmake_minimum_required(VERSION 3.10)
project(cosim_step_kernel C)
add_library(cosim_step_kernel SHARED step_kernel.c)
set_target_properties(cosim_step_kernel PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
# bit-identical to the Python path: no fused multiply-adds, no fast-math
target_compile_options(cosim_step_kernel PRIVATE -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra)
target_link_libraries(cosim_step_kernel m)
