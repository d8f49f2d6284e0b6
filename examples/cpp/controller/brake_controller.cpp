// An outside controller for the swarm runtime, in C++17 on libswarm: robot ROBOT's commands in
// place of its robot_agent (a `command = "external"` stream).
//
// The law is the simplest there is, braking to a stop and holding there (a_c = -K_V * v_hat,
// v_c = 0); put your own in control(). libswarm does the rest of the contract: the domain, the
// command service and its QoS, the one-publisher rule (the world takes robot ROBOT's commands
// only from this process), the header stamps, the wake-up, the checks (no NaN reaches the
// world), the run's start (swarm/run/info) and its end.
//
//   swarm run --mode lockstep --external command:0 --domain demo &
//   build/controller/brake_controller --domain demo --robot 0
//
// Each control tick t = k*T it answers robot ROBOT's odometry of t with the command for t
// (header.sample_time_ns = t, the odometry it used in odom_seq / odom_*_time_ns); in lock-step
// the world waits for it.

#include <swarm.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>

namespace {

constexpr double K_V = 2.0;  // 1/s, the velocity gain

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

// The control law: the tick's odometry in, the command out.
SwarmCommand control(const SwarmOdometry& odom) {
    SwarmCommand cmd{};
    cmd.a_c[0] = -K_V * odom.v_hat[0];
    cmd.a_c[1] = -K_V * odom.v_hat[1];
    return cmd;  // v_c = 0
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
        if (k + 1 >= argc) throw std::invalid_argument("usage: brake_controller [--domain D] [--robot I] [--wait S]");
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
    const std::string name = "brake_controller_cpp-" + std::to_string(a.robot);
    SwarmDomain* raw_domain = nullptr;
    check(swarm_domain_open(a.domain.c_str(), name.c_str(), &raw_domain), "joining the domain");
    std::unique_ptr<SwarmDomain, CloseDomain> domain(raw_domain);

    // the publisher first: swarm run starts (and publishes swarm/run/info) once it exists
    SwarmPublisher* raw_pub = nullptr;
    check(swarm_publisher_create(domain.get(), SWARM_STREAM_COMMAND, a.robot, &raw_pub), "creating the publisher");
    std::unique_ptr<SwarmPublisher, DestroyPublisher> pub(raw_pub);
    SwarmSubscriber* raw_odom = nullptr;
    check(swarm_subscriber_create(domain.get(), SWARM_STREAM_ODOMETRY, a.robot, &raw_odom), "subscribing to the odometry");
    std::unique_ptr<SwarmSubscriber, DestroySubscriber> odom_sub(raw_odom);

    SwarmRunInfo info{};
    check(swarm_wait_run_info(domain.get(), static_cast<uint64_t>(a.wait_s * 1e9), &info, sizeof info), "waiting for swarm/run/info");
    if (a.robot >= info.robots) throw std::invalid_argument("robot " + std::to_string(a.robot) + " does not exist (the run has " + std::to_string(info.robots) + ")");
    std::fprintf(stderr, "brake_controller (C++): commanding robot %u, T = %.1f ms\n", a.robot,
                 static_cast<double>(info.control_period_ns) / 1e6);

    uint64_t sent = 0;
    while (!g_stop) {
        SwarmOdometry odom{};
        const SwarmStatus s = swarm_wait_tick(odom_sub.get(), info.control_period_ns, 100000000ull, &odom, sizeof odom);
        if (s == SWARM_STATUS_TIMEOUT) continue;
        if (s == SWARM_STATUS_ENDED) break;  // the world left: the run is over
        check(s, "waiting for the odometry of a tick");
        SwarmCommand cmd = control(odom);
        cmd.header.sample_time_ns = odom.header.sample_time_ns;  // the tick the command is for
        cmd.odom_seq = odom.header.seq;
        cmd.odom_sample_time_ns = odom.header.sample_time_ns;
        cmd.odom_publish_time_ns = odom.header.publish_time_ns;
        check(swarm_publish(pub.get(), &cmd, sizeof cmd), "publishing the command");
        ++sent;
    }
    std::fprintf(stderr, "brake_controller (C++): sent %llu commands\n", static_cast<unsigned long long>(sent));
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    try {
        return run(parse(argc, argv));
    } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "brake_controller: %s\n", e.what());
        return 2;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "brake_controller: %s\n", e.what());
        return 1;
    }
}
