// An outside relative sensor for the swarm runtime, in C++17 on libswarm.
//
// It joins a run's domain, publishes robot ROBOT's neighbour set on swarm/robot/ROBOT/neighbors
// in place of the simulated relative_sensor, computed from the world's truth at every control
// tick: every other active robot within r_d, exact relative state p_i - p_j and v_i - v_j,
// nearest first (ties by index), at most SWARM_NEIGHBOR_CAPACITY. libswarm does the rest of the
// contract: the domain, the service and its QoS, the one-publisher rule, the header stamps, the
// wake-up after each sample, the checks, the run's start (swarm/run/info) and its end.
//
//   swarm run --mode lockstep --external neighbors:0 --domain demo &
//   build/sensor/neighbor_sensor --domain demo --robot 0
//
// Put a real sensor driver where sense() is.

#include "swarm_example.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

namespace {

using namespace swarm_example;

// Robot i's neighbour set from the truth, as relative_sensor::sense computes it (the same float
// operations in the same order: squared distance, ties by robot index).
void sense(const SwarmTruth& truth, uint32_t i, double r_d, SwarmNeighbors& out) {
    const SwarmRobotTruth& me = truth.robots[i];
    std::vector<std::pair<double, uint32_t>> found;
    if (me.active & SWARM_FLAG_ACTIVE) {
        for (uint32_t j = 0; j < truth.count; ++j) {
            const SwarmRobotTruth& other = truth.robots[j];
            if (j == i || !(other.active & SWARM_FLAG_ACTIVE)) continue;
            const double dx = me.p[0] - other.p[0];
            const double dy = me.p[1] - other.p[1];
            const double d2 = dx * dx + dy * dy;
            if (d2 <= r_d * r_d) found.emplace_back(d2, j);
        }
    }
    std::sort(found.begin(), found.end());
    const size_t kept = std::min<size_t>(found.size(), SWARM_NEIGHBOR_CAPACITY);
    out.count = static_cast<uint32_t>(kept);
    out.truncated = static_cast<uint32_t>(found.size() - kept);
    std::memset(out.rel, 0, sizeof out.rel);
    for (size_t k = 0; k < kept; ++k) {
        const SwarmRobotTruth& other = truth.robots[found[k].second];
        out.rel[k].p[0] = me.p[0] - other.p[0];
        out.rel[k].p[1] = me.p[1] - other.p[1];
        out.rel[k].v[0] = me.v[0] - other.v[0];
        out.rel[k].v[1] = me.v[1] - other.v[1];
    }
}

int run(const Args& a) {
    const std::string name = "neighbor_sensor_cpp-" + std::to_string(a.robot);
    const Joined j = join(a, name, SWARM_STREAM_NEIGHBORS, SWARM_STREAM_TRUTH, 0);
    const SwarmRunInfo& info = j.info;
    std::fprintf(stderr, "neighbor_sensor (C++): run of %u robots, %s, T = %.1f ms, r_d = %g m; publishing swarm/robot/%u/neighbors\n",
                 info.robots, info.mode == SWARM_RUN_MODE_LOCKSTEP ? "lockstep" : "realtime",
                 static_cast<double>(info.control_period_ns) / 1e6, info.r_d, a.robot);

    static SwarmTruth truth;  // 74 KB: not on the stack
    static SwarmNeighbors out;
    uint64_t published = 0;
    while (!g_stop) {
        const SwarmStatus s = swarm_wait_tick(j.sub.get(), info.control_period_ns, 100000000ull, &truth, sizeof truth);
        if (s == SWARM_STATUS_TIMEOUT) continue;
        if (s == SWARM_STATUS_ENDED) break;  // the world left: the run is over
        check(s, "waiting for the truth of a tick");
        sense(truth, a.robot, info.r_d, out);
        out.header.sample_time_ns = truth.header.sample_time_ns;  // the time of the truth sensed
        check(swarm_publish(j.pub.get(), &out, sizeof out), "publishing the neighbours");
        ++published;
    }
    std::fprintf(stderr, "neighbor_sensor (C++): published %llu samples\n", static_cast<unsigned long long>(published));
    return 0;
}

}  // namespace

int main(int argc, char** argv) { return main_of(argc, argv, "neighbor_sensor", run); }
