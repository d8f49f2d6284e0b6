"""The package's ctypes layouts agree with the committed C header (contract/swarm_msgs.h, made by
`swarm contract --c` from the same table as `msgs.py`): every size, alignment, field offset and
type name the header asserts."""

import ctypes
import re
from pathlib import Path

import pytest

from swarm_client import msgs as m

HEADER = Path(__file__).resolve().parents[2] / "contract" / "swarm_msgs.h"


def header():
    if not HEADER.is_file():
        pytest.skip(f"{HEADER} not here (the package's tests run from the repository)")
    return HEADER.read_text()


def test_sizes_alignments_and_offsets_equal_the_c_headers():
    h = header()
    sizes = re.findall(r"static_assert\(sizeof\(Swarm(\w+)\) == (\d+)", h)
    aligns = re.findall(r"static_assert\(SWARM_ALIGNOF\(Swarm(\w+)\) == (\d+)", h)
    offsets = re.findall(r"static_assert\(offsetof\(Swarm(\w+), (\w+)\) == (\d+)", h)
    assert len(sizes) == len(m.LAYOUT) == len(aligns), (sizes, list(m.LAYOUT))
    for name, size in sizes:
        assert ctypes.sizeof(getattr(m, name)) == int(size), name
    for name, align in aligns:
        assert ctypes.alignment(getattr(m, name)) == int(align), name
    assert len(offsets) == sum(len(f) for _, _, f in m.LAYOUT.values())
    for name, field, off in offsets:
        assert getattr(getattr(m, name), field).offset == int(off), f"{name}.{field}"
    m.check_layout()


def test_type_names_equal_the_c_headers():
    names = re.findall(r'IOX2_TYPE_NAME = "(swarm::\w+)"', header())
    assert names == [getattr(m, n).type_name() for n in m.LAYOUT]


def test_constants_and_services_equal_the_c_headers():
    h = header()
    for name in ("MAX_ROBOTS", "NEIGHBOR_CAPACITY", "FLAG_ACTIVE", "FLAG_FALLBACK_BRAKE", "FLAG_NO_COMMAND"):
        got = re.search(rf"#define SWARM_{name} (\w+)", h)
        assert got and int(got.group(1).rstrip("uU"), 0) == getattr(m, name), name
    for name in ("TRUTH_SERVICE", "RUN_INFO_SERVICE"):
        assert f'#define SWARM_{name} "{getattr(m, name)}"' in h, name


def test_qos_equals_the_c_headers():
    h = header()
    tables = {n: getattr(m, n) for n in dir(m) if n.endswith("_QOS") and isinstance(getattr(m, n), dict) and n != "ROBOT_TOPIC_QOS"}
    assert len(tables) >= 7, tables
    for table, qos in tables.items():
        for key, value in qos.items():
            got = re.search(rf"#define SWARM_{table}_{key.upper()} (\w+)", h)
            assert got, f"SWARM_{table}_{key.upper()} not in the header"
            assert int(got.group(1).rstrip("uU")) == int(value), f"{table}.{key}"
