"""The neighbour rule (docs/CONTRACT.md, "The neighbour rule, exactly"), in Python.

The same float operations in the same order as the simulated relative sensor
(`relative_sensor/src/lib.rs` `sense`): squared distance, then robot index; so a sensor on it
gives `swarm sim`'s digest in lock-step (tested by `tools/tests/python_client.rs`).
"""

import ctypes

from . import msgs as m


def sense(truth, i: int, r_d: float, out=None):
    """Robot i's neighbour set (`msgs.Neighbors`, header not stamped) from a `msgs.Truth`:
    every other active robot within r_d, p_i - p_j and v_i - v_j, nearest first, at most
    NEIGHBOR_CAPACITY, `truncated` = how many more; an inactive robot senses nothing."""
    if not 0 <= i < truth.count:
        raise ValueError(f"robot {i} does not exist (the run has {truth.count})")
    out = m.Neighbors() if out is None else out
    me = truth.robots[i]
    found = []
    if me.active & m.FLAG_ACTIVE:
        r2 = r_d * r_d
        for j in range(truth.count):
            other = truth.robots[j]
            if j == i or not other.active & m.FLAG_ACTIVE:
                continue
            dx = me.p[0] - other.p[0]
            dy = me.p[1] - other.p[1]
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                found.append((d2, j))
    found.sort()
    kept = found[: m.NEIGHBOR_CAPACITY]
    out.count = len(kept)
    out.truncated = len(found) - len(kept)
    ctypes.memset(ctypes.addressof(out.rel), 0, ctypes.sizeof(out.rel))
    for k, (_, j) in enumerate(kept):
        other = truth.robots[j]
        rel = out.rel[k]
        rel.p[0] = me.p[0] - other.p[0]
        rel.p[1] = me.p[1] - other.p[1]
        rel.v[0] = me.v[0] - other.v[0]
        rel.v[1] = me.v[1] - other.v[1]
    return out
