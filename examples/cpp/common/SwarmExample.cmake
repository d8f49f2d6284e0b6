# What the C++ examples' CMakeLists share: C++17 without extensions, libswarm's package
# (find_package(Swarm CONFIG), installed by scripts/install-c) and swarm_example(NAME SOURCE): an
# executable with warnings as errors, linked to Swarm::swarm, seeing common/swarm_example.hpp.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(Swarm 0.1 REQUIRED CONFIG)

set(SWARM_EXAMPLE_COMMON ${CMAKE_CURRENT_LIST_DIR})

function(swarm_example name source)
    add_executable(${name} ${source})
    target_compile_options(${name} PRIVATE -Wall -Wextra -Werror)
    target_include_directories(${name} PRIVATE ${SWARM_EXAMPLE_COMMON})
    target_link_libraries(${name} PRIVATE Swarm::swarm)
endfunction()
