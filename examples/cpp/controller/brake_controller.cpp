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

#include "swarm_example.hpp"

#include <cstdio>
#include <string>

namespace {

using namespace swarm_example;

constexpr double K_V = 2.0;  // 1/s, the velocity gain

// The control law: the tick's odometry in, the command out.
SwarmCommand control(const SwarmOdometry& odom) {
    SwarmCommand cmd{};
    cmd.a_c[0] = -K_V * odom.v_hat[0];
    cmd.a_c[1] = -K_V * odom.v_hat[1];
    return cmd;  // v_c = 0
}

int run(const Args& a) {
    const std::string name = "brake_controller_cpp-" + std::to_string(a.robot);
    const Joined j = join(a, name, SWARM_STREAM_COMMAND, SWARM_STREAM_ODOMETRY, a.robot);
    const SwarmRunInfo& info = j.info;
    std::fprintf(stderr, "brake_controller (C++): commanding robot %u, T = %.1f ms\n", a.robot,
                 static_cast<double>(info.control_period_ns) / 1e6);

    uint64_t sent = 0;
    while (!g_stop) {
        SwarmOdometry odom{};
        const SwarmStatus s = swarm_wait_tick(j.sub.get(), info.control_period_ns, 100000000ull, &odom, sizeof odom);
        if (s == SWARM_STATUS_TIMEOUT) continue;
        if (s == SWARM_STATUS_ENDED) break;  // the world left: the run is over
        check(s, "waiting for the odometry of a tick");
        SwarmCommand cmd = control(odom);
        cmd.header.sample_time_ns = odom.header.sample_time_ns;  // the tick the command is for
        cmd.odom_seq = odom.header.seq;
        cmd.odom_sample_time_ns = odom.header.sample_time_ns;
        cmd.odom_publish_time_ns = odom.header.publish_time_ns;
        check(swarm_publish(j.pub.get(), &cmd, sizeof cmd), "publishing the command");
        ++sent;
    }
    std::fprintf(stderr, "brake_controller (C++): sent %llu commands\n", static_cast<unsigned long long>(sent));
    return 0;
}

}  // namespace

int main(int argc, char** argv) { return main_of(argc, argv, "brake_controller", run); }
