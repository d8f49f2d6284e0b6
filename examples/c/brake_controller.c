/* An outside controller for the swarm runtime, in C11 on libswarm: robot ROBOT's commands in
 * place of its robot_agent. The law here is the simplest there is, braking to a stop and holding
 * there (a_c = -K_V * v_hat, v_c = 0); put your own where control() is. Everything else of the
 * contract is libswarm's: the domain, the command service and its QoS, the one-publisher rule
 * (the world takes robot ROBOT's commands only from this process), the header stamps, the
 * wake-up, the checks (no NaN reaches the world), the run's start and end.
 *
 *   swarm run --mode lockstep --external command:0 --domain demo &
 *   cc -std=c11 brake_controller.c $(pkg-config --cflags --libs swarm) -o brake_controller
 *   ./brake_controller demo 0
 *
 * Each control tick t = k*T: the world publishes robot ROBOT's odometry of t, this program
 * answers the command for t (header.sample_time_ns = t, the inputs it used named in
 * odom_seq / odom_sample_time_ns / odom_publish_time_ns); lock-step, the world waits for it. */
#include <swarm.h>

#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define K_V 2.0 /* 1/s, the velocity gain */

static volatile sig_atomic_t stop = 0;
static void on_signal(int sig) { (void)sig; stop = 1; }

static int failed(SwarmStatus s, const char *what) {
    fprintf(stderr, "brake_controller: %s: %s: %s\n", what, swarm_status_name(s), swarm_last_error());
    return 1;
}

/* The control law: odometry of the tick in, command out. */
static void control(const SwarmOdometry *odom, SwarmCommand *cmd) {
    cmd->a_c[0] = -K_V * odom->v_hat[0];
    cmd->a_c[1] = -K_V * odom->v_hat[1];
    cmd->v_c[0] = 0.0;
    cmd->v_c[1] = 0.0;
}

int main(int argc, char **argv) {
    const char *domain = argc > 1 ? argv[1] : SWARM_DEFAULT_DOMAIN;
    char *end = NULL;
    unsigned long robot = argc > 2 ? strtoul(argv[2], &end, 10) : 0;
    if (argc > 3 || (argc > 2 && (*end != '\0' || robot >= SWARM_MAX_ROBOTS))) {
        fprintf(stderr, "usage: brake_controller [DOMAIN] [ROBOT 0..%u]\n", SWARM_MAX_ROBOTS - 1);
        return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    SwarmDomain *d = NULL;
    SwarmPublisher *cmd_pub = NULL;
    SwarmSubscriber *odom_sub = NULL;
    SwarmStatus s = swarm_domain_open(domain, "brake_controller", &d);
    if (s != SWARM_STATUS_OK) return failed(s, "joining the domain");
    /* the publisher before the wait: swarm run starts once every outside publisher exists */
    s = swarm_publisher_create(d, SWARM_STREAM_COMMAND, (uint32_t)robot, &cmd_pub);
    if (s == SWARM_STATUS_OK) s = swarm_subscriber_create(d, SWARM_STREAM_ODOMETRY, (uint32_t)robot, &odom_sub);
    SwarmRunInfo info;
    memset(&info, 0, sizeof info);
    if (s == SWARM_STATUS_OK) s = swarm_wait_run_info(d, 60000000000ull, &info, sizeof info);
    if (s != SWARM_STATUS_OK) {
        int rc = failed(s, "starting");
        swarm_subscriber_destroy(odom_sub);
        swarm_publisher_destroy(cmd_pub);
        swarm_domain_close(d);
        return rc;
    }
    fprintf(stderr, "brake_controller: commanding robot %lu, T = %.1f ms\n", robot, (double)info.control_period_ns / 1e6);

    unsigned long long sent = 0;
    int rc = 0;
    while (!stop) {
        SwarmOdometry odom;
        s = swarm_wait_tick(odom_sub, info.control_period_ns, 100000000ull, &odom, sizeof odom);
        if (s == SWARM_STATUS_TIMEOUT) continue;
        if (s == SWARM_STATUS_ENDED) break; /* the world left: the run is over */
        if (s != SWARM_STATUS_OK) { rc = failed(s, "waiting for a tick"); break; }
        SwarmCommand cmd;
        memset(&cmd, 0, sizeof cmd);
        cmd.header.sample_time_ns = odom.header.sample_time_ns; /* the tick the command is for */
        cmd.odom_seq = odom.header.seq;
        cmd.odom_sample_time_ns = odom.header.sample_time_ns;
        cmd.odom_publish_time_ns = odom.header.publish_time_ns;
        control(&odom, &cmd);
        s = swarm_publish(cmd_pub, &cmd, sizeof cmd);
        if (s != SWARM_STATUS_OK) { rc = failed(s, "publishing the command"); break; }
        ++sent;
    }
    fprintf(stderr, "brake_controller: sent %llu commands\n", sent);
    swarm_subscriber_destroy(odom_sub);
    swarm_publisher_destroy(cmd_pub);
    swarm_domain_close(d);
    return rc;
}
