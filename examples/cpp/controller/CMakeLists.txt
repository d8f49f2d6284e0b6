# The C++ outside controller on libswarm. Build it against an installed libswarm:
#   cargo build --release --workspace && scripts/install-c /tmp/swarm-c
#   cmake -S examples/cpp/controller -B build/controller -DCMAKE_PREFIX_PATH=/tmp/swarm-c && cmake --build build/controller
cmake_minimum_required(VERSION 3.16)
project(swarm_brake_controller LANGUAGES CXX)

include(${CMAKE_CURRENT_LIST_DIR}/../common/SwarmExample.cmake)
swarm_example(brake_controller brake_controller.cpp)
