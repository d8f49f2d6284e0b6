# The C++ neighbour sensor on libswarm. Build it against an installed libswarm:
#   cargo build --release --workspace && scripts/install-c /tmp/swarm-c
#   cmake -S examples/cpp/sensor -B build/sensor -DCMAKE_PREFIX_PATH=/tmp/swarm-c && cmake --build build/sensor
cmake_minimum_required(VERSION 3.16)
project(swarm_neighbor_sensor LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(Swarm 0.1 REQUIRED CONFIG)

add_executable(neighbor_sensor neighbor_sensor.cpp)
target_compile_options(neighbor_sensor PRIVATE -Wall -Wextra -Werror)
target_link_libraries(neighbor_sensor PRIVATE Swarm::swarm)
