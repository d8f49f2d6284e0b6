# The C++ outside controller on libswarm. Build it against an installed libswarm:
#   cargo build --release --workspace && scripts/install-c /tmp/swarm-c
#   cmake -S examples/cpp/controller -B build/controller -DCMAKE_PREFIX_PATH=/tmp/swarm-c && cmake --build build/controller
cmake_minimum_required(VERSION 3.16)
project(swarm_brake_controller LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(Swarm 0.1 REQUIRED CONFIG)

add_executable(brake_controller brake_controller.cpp)
target_compile_options(brake_controller PRIVATE -Wall -Wextra -Werror)
target_link_libraries(brake_controller PRIVATE Swarm::swarm)
