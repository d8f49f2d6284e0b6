"""A sensor dropout gives the fallback at the exact tick.

The test is robot 0's neighbour sensor in a lock-step run, stepped tick by tick: it answers the
first ticks with the exact neighbour set, then drops out (the placeholder "nothing this tick",
as the simulated sensor's `sensor_dropout`). The agent uses its last neighbour set for two ticks
(stale) and brakes at the third: a stream with no new valid sample for 3 control periods is
silent (docs/CONTRACT.md, "Deadline"), and that is the tick the brake must come, not one later.
"""

from swarm_client import msgs

SILENT_AFTER = 3  # control periods without a valid sample: the stream is silent
DROP_FROM = 10  # the first tick the sensor drops out


def test_robot_0_brakes_at_the_third_tick_of_a_dropout(swarm_run, swarm_lockstep):
    run = swarm_run(
        "paper-sim",
        mode="lockstep",
        external=["neighbors:0"],
        set={"duration_s": 2.0, "timing.lockstep_input_timeout_s": 60.0},
    )
    steps = swarm_lockstep(run, robot=0)
    flags = []
    for k in range(DROP_FROM + 6):
        truth = steps.next_tick()
        assert truth.header.sample_time_ns == k * steps.info.control_period_ns
        steps.answer(truth, fault="dropout" if k >= DROP_FROM else None)
        flags.append(steps.command(truth).flags)
    first_brake = DROP_FROM + SILENT_AFTER - 1
    assert flags[:first_brake] == [0] * first_brake, flags
    assert all(f == msgs.FLAG_FALLBACK_BRAKE for f in flags[first_brake:]), flags
    run.stop()
    silent = [e for e in run.events() if e["event"] == "stream_silent" and e.get("robot") == 0]
    assert silent, run.events()
