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

#include <swarm.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace {

volatile std::sig_atomic_t g_stop = 0;

void on_signal(int) { g_stop = 1; }

// A failed libswarm call as an exception: its status name and message.
void check(SwarmStatus s, const char* what) {
    if (s != SWARM_STATUS_OK) {
        throw std::runtime_error(std::string(what) + ": " + swarm_status_name(s) + ": " + swarm_last_error());
    }
}

struct CloseDomain { void operator()(SwarmDomain* d) const { swarm_domain_close(d); } };
struct DestroyPublisher { void operator()(SwarmPublisher* p) const { swarm_publisher_destroy(p); } };
struct DestroySubscriber { void operator()(SwarmSubscriber* s) const { swarm_subscriber_destroy(s); } };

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

struct Args {
    std::string domain = SWARM_DEFAULT_DOMAIN;
    uint32_t robot = 0;
    double wait_s = 60.0;
};

Args parse(int argc, char** argv) {
    Args a;
    for (int k = 1; k < argc; ++k) {
        const std::string flag = argv[k];
        if (k + 1 >= argc) throw std::invalid_argument("usage: neighbor_sensor [--domain D] [--robot I] [--wait S]");
        const std::string value = argv[++k];
        char* end = nullptr;
        if (flag == "--domain") {
            a.domain = value;
        } else if (flag == "--robot") {
            const unsigned long r = std::strtoul(value.c_str(), &end, 10);
            if (*end != '\0' || r >= SWARM_MAX_ROBOTS) throw std::invalid_argument("--robot must be 0.." + std::to_string(SWARM_MAX_ROBOTS - 1));
            a.robot = static_cast<uint32_t>(r);
        } else if (flag == "--wait") {
            a.wait_s = std::strtod(value.c_str(), &end);
            if (*end != '\0' || !(a.wait_s > 0.0)) throw std::invalid_argument("--wait must be a positive number of seconds");
        } else {
            throw std::invalid_argument("unknown option " + flag + " (--domain, --robot, --wait)");
        }
    }
    return a;
}

int run(const Args& a) {
    const std::string name = "neighbor_sensor_cpp-" + std::to_string(a.robot);
    SwarmDomain* raw_domain = nullptr;
    check(swarm_domain_open(a.domain.c_str(), name.c_str(), &raw_domain), "joining the domain");
    std::unique_ptr<SwarmDomain, CloseDomain> domain(raw_domain);

    // the publisher first: swarm run starts (and publishes swarm/run/info) once it exists
    SwarmPublisher* raw_pub = nullptr;
    check(swarm_publisher_create(domain.get(), SWARM_STREAM_NEIGHBORS, a.robot, &raw_pub), "creating the publisher");
    std::unique_ptr<SwarmPublisher, DestroyPublisher> pub(raw_pub);
    SwarmSubscriber* raw_truth = nullptr;
    check(swarm_subscriber_create(domain.get(), SWARM_STREAM_TRUTH, 0, &raw_truth), "subscribing to the truth");
    std::unique_ptr<SwarmSubscriber, DestroySubscriber> truth_sub(raw_truth);

    SwarmRunInfo info{};
    const uint64_t wait_ns = static_cast<uint64_t>(a.wait_s * 1e9);
    check(swarm_wait_run_info(domain.get(), wait_ns, &info, sizeof info), "waiting for swarm/run/info");
    if (a.robot >= info.robots) throw std::invalid_argument("robot " + std::to_string(a.robot) + " does not exist (the run has " + std::to_string(info.robots) + ")");
    std::fprintf(stderr, "neighbor_sensor (C++): run of %u robots, %s, T = %.1f ms, r_d = %g m; publishing swarm/robot/%u/neighbors\n",
                 info.robots, info.mode == SWARM_RUN_MODE_LOCKSTEP ? "lockstep" : "realtime",
                 static_cast<double>(info.control_period_ns) / 1e6, info.r_d, a.robot);

    static SwarmTruth truth;  // 9 KB: not on the stack
    static SwarmNeighbors out;
    uint64_t published = 0;
    while (!g_stop) {
        const SwarmStatus s = swarm_wait_tick(truth_sub.get(), info.control_period_ns, 100000000ull, &truth, sizeof truth);
        if (s == SWARM_STATUS_TIMEOUT) continue;
        if (s == SWARM_STATUS_ENDED) break;  // the world left: the run is over
        check(s, "waiting for the truth of a tick");
        sense(truth, a.robot, info.r_d, out);
        out.header.sample_time_ns = truth.header.sample_time_ns;  // the time of the truth sensed
        check(swarm_publish(pub.get(), &out, sizeof out), "publishing the neighbours");
        ++published;
    }
    std::fprintf(stderr, "neighbor_sensor (C++): published %llu samples\n", static_cast<unsigned long long>(published));
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    try {
        return run(parse(argc, argv));
    } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "neighbor_sensor: %s\n", e.what());
        return 2;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "neighbor_sensor: %s\n", e.what());
        return 1;
    }
}
