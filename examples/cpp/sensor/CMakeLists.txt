# The C++ neighbour sensor on libswarm. Build it against an installed libswarm:
#   cargo build --release --workspace && scripts/install-c /tmp/swarm-c
#   cmake -S examples/cpp/sensor -B build/sensor -DCMAKE_PREFIX_PATH=/tmp/swarm-c && cmake --build build/sensor
cmake_minimum_required(VERSION 3.16)
project(swarm_neighbor_sensor LANGUAGES CXX)

include(${CMAKE_CURRENT_LIST_DIR}/../common/SwarmExample.cmake)
swarm_example(neighbor_sensor neighbor_sensor.cpp)
