// What the C++ examples on libswarm share: the Ctrl-C flag, libswarm errors as exceptions, the
// domain, publisher and subscriber as RAII handles, the command line (--domain, --robot, --wait),
// joining a run (publisher first, then swarm/run/info) and main's exit codes (2: bad arguments,
// 1: a failed run). An example includes it and writes only its own work (see sensor/, controller/).

#pragma once

#include <swarm.h>

#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>

namespace swarm_example {

inline volatile std::sig_atomic_t g_stop = 0;

inline void on_signal(int) { g_stop = 1; }

// A failed libswarm call as an exception: its status name and message.
inline void check(SwarmStatus s, const char* what) {
    if (s != SWARM_STATUS_OK) {
        throw std::runtime_error(std::string(what) + ": " + swarm_status_name(s) + ": " + swarm_last_error());
    }
}

struct CloseDomain { void operator()(SwarmDomain* d) const { swarm_domain_close(d); } };
struct DestroyPublisher { void operator()(SwarmPublisher* p) const { swarm_publisher_destroy(p); } };
struct DestroySubscriber { void operator()(SwarmSubscriber* s) const { swarm_subscriber_destroy(s); } };
using Domain = std::unique_ptr<SwarmDomain, CloseDomain>;
using Publisher = std::unique_ptr<SwarmPublisher, DestroyPublisher>;
using Subscriber = std::unique_ptr<SwarmSubscriber, DestroySubscriber>;

struct Args {
    std::string domain = SWARM_DEFAULT_DOMAIN;
    uint32_t robot = 0;
    double wait_s = 60.0;
};

// --domain D, --robot I, --wait S; anything else is std::invalid_argument naming the fix.
inline Args parse(int argc, char** argv, const char* program) {
    Args a;
    for (int k = 1; k < argc; ++k) {
        const std::string flag = argv[k];
        if (k + 1 >= argc) throw std::invalid_argument(std::string("usage: ") + program + " [--domain D] [--robot I] [--wait S]");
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

// A participant of one run: the domain joined as `name`, the publisher of `publish` for robot
// a.robot created first (swarm run starts, and publishes swarm/run/info, once it exists), the
// subscriber of `subscribe` (robot `subscribe_robot`), then the run's information, waited for at
// most a.wait_s; a robot the run does not have is std::invalid_argument.
struct Joined {
    Domain domain;
    Publisher pub;
    Subscriber sub;
    SwarmRunInfo info{};
};

inline Joined join(const Args& a, const std::string& name, uint32_t publish, uint32_t subscribe, uint32_t subscribe_robot) {
    Joined j;
    SwarmDomain* raw_domain = nullptr;
    check(swarm_domain_open(a.domain.c_str(), name.c_str(), &raw_domain), "joining the domain");
    j.domain.reset(raw_domain);
    SwarmPublisher* raw_pub = nullptr;
    check(swarm_publisher_create(j.domain.get(), publish, a.robot, &raw_pub), "creating the publisher");
    j.pub.reset(raw_pub);
    SwarmSubscriber* raw_sub = nullptr;
    check(swarm_subscriber_create(j.domain.get(), subscribe, subscribe_robot, &raw_sub), "subscribing");
    j.sub.reset(raw_sub);
    const uint64_t wait_ns = static_cast<uint64_t>(a.wait_s * 1e9);
    check(swarm_wait_run_info(j.domain.get(), wait_ns, &j.info, sizeof j.info), "waiting for swarm/run/info");
    if (a.robot >= j.info.robots) throw std::invalid_argument("robot " + std::to_string(a.robot) + " does not exist (the run has " + std::to_string(j.info.robots) + ")");
    return j;
}

// main() of an example: Ctrl-C and SIGTERM end `run` at its next tick; exit 2 for bad
// arguments, 1 for a failed run, each with one line naming `program`.
template <typename Run>
int main_of(int argc, char** argv, const char* program, Run run) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    try {
        return run(parse(argc, argv, program));
    } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "%s: %s\n", program, e.what());
        return 2;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "%s: %s\n", program, e.what());
        return 1;
    }
}

}  // namespace swarm_example
