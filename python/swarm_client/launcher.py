"""`SwarmRun`: a `swarm run` started from Python, its results, and a clean stop.

It drives the `swarm` binary (found by `find_swarm`: an explicit path, else `$SWARM_BIN`, else
`swarm` on the PATH; `swarm run` finds world, relative_sensor and robot_agent beside it).
"""

import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

from . import msgs as m
from .client import Domain, SwarmError

STOP_GRACE_S = 30.0  # after SIGINT: swarm run stops its children (SIGKILL after 1 s) and cleans up


def find_swarm(explicit=None) -> str:
    """The `swarm` binary: `explicit`, else `$SWARM_BIN`, else `swarm` on the PATH."""
    for what, path in (("--swarm-bin", explicit), ("SWARM_BIN", os.environ.get("SWARM_BIN"))):
        if path:
            if not (os.path.isfile(path) and os.access(path, os.X_OK)):
                raise SwarmError(f"{what} {path!r} is not an executable file: point it at target/release/swarm")
            return str(path)
    found = shutil.which("swarm")
    if found is None:
        raise SwarmError(
            "no `swarm` binary: build it (cargo build --release --workspace) and put target/release on "
            "the PATH, set SWARM_BIN, or pass pytest --swarm-bin PATH"
        )
    return found


def toml_value(v) -> str:
    """A Python value as the TOML literal `swarm run --set KEY=VALUE` parses."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{v} has no TOML form a scenario accepts")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a basic TOML string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as a scenario value")


def domain_files(domain: str):
    """The domain's files still under /dev/shm: iceoryx2's root directory, its shared memory and
    `swarm run`'s domain lock (what runtime::ipc::leftover_files lists, and the lock)."""
    prefix = m.domain_prefix(domain)
    out = []
    root = Path(m.domain_root(domain))
    for p in (root, root.with_name(root.name + ".lock")):
        if p.exists():
            out.append(str(p))
    shm = Path("/dev/shm")
    out += sorted(str(p) for p in shm.glob(prefix + "*")) if shm.is_dir() else []
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


class SwarmRun:
    """One `swarm run`, started in the background.

    `scenario` is a built-in name or a TOML file; `external` the streams an outside program
    (this test) publishes (`"neighbors:0"`, `"command:1-3"`); `set` any scenario field by dotted
    path (`{"duration_s": 2, "controller.k4": 0.5}`); `faults` the `[faults]` table by name
    (`{"sensor_dropout": 0.2, "agent_stall": [{"robot": 2, "start_s": 1, "duration_s": 0.3}]}`).
    """

    def __init__(
        self,
        scenario="paper-sim",
        *,
        mode="lockstep",
        external=(),
        set=None,
        faults=None,
        domain,
        out,
        swarm=None,
        record=False,
        external_timeout=60.0,
        args=(),
    ):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode {mode!r}: use 'lockstep' or 'realtime'")
        m.validate_domain(domain)
        self.scenario, self.mode, self.domain = str(scenario), mode, domain
        self.external = [external] if isinstance(external, str) else list(external)
        self.run_dir = Path(out)
        self.log_path = self.run_dir.with_name(self.run_dir.name + ".log")
        self.swarm = find_swarm(swarm)
        cmd = [self.swarm, "run", self.scenario, "--mode", mode, "--domain", domain, "--out", str(self.run_dir)]
        cmd += ["--json", "--external-timeout", str(float(external_timeout))]
        if not record:
            cmd.append("--no-record")
        for e in self.external:
            cmd += ["--external", e]
        for k, v in (set or {}).items():
            cmd += ["--set", f"{k}={toml_value(v)}"]
        for k, v in (faults or {}).items():
            cmd += ["--set", f"faults.{k}={toml_value(v)}"]
        cmd += [str(a) for a in args]
        self.command = cmd
        self._clients = []
        self._proc = None
        self.returncode = None
        self.summary = None

    def start(self) -> "SwarmRun":
        self.run_dir.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "wb")
        self._proc = subprocess.Popen(self.command, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL)
        return self

    @property
    def pid(self) -> int:
        return self._proc.pid

    def log(self) -> str:
        """What `swarm run` printed on stderr so far."""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def client(self, node_name="swarm_client") -> Domain:
        """A `Domain` joined to this run's domain; closed by `stop()` / `wait()` before the
        launcher cleans up (it waits for outside nodes to leave)."""
        d = Domain(self.domain, node_name)
        self._clients.append(d)
        return d

    def close_clients(self) -> None:
        while self._clients:
            self._clients.pop().close()

    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def wait(self, timeout_s: float = 300.0, check: bool = True):
        """Waits for the run to end; returns its summary (a dict, the world's `summary.json`).
        `check`: raise SwarmError (with the launcher's log) on a non-zero exit."""
        self.close_clients()
        try:
            out, _ = self._proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.stop()
            raise SwarmError(f"the run did not end within {timeout_s} s (stopped it); log:\n{self.log()[-4000:]}")
        return self._finished(out, check)

    def stop(self, check: bool = False):
        """Stops the run as Ctrl-C does (SIGINT: the launcher stops its children and removes the
        domain's files), SIGKILL if it has not ended within STOP_GRACE_S. Returns the summary so
        far (None if the world wrote none). Safe to call twice."""
        self.close_clients()
        if self._proc is None:
            return None
        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGINT)
            try:
                out, _ = self._proc.communicate(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                out, _ = self._proc.communicate()
            return self._finished(out, check)
        if self.returncode is None:
            out, _ = self._proc.communicate()
            return self._finished(out, check)
        return self.summary

    def _finished(self, out: bytes, check: bool):
        self.returncode = self._proc.returncode
        self._log.close()
        try:
            self.summary = json.loads(out.decode().strip().splitlines()[-1]) if out.strip() else None
        except (ValueError, IndexError):
            self.summary = None
        if self.summary is None:
            self.summary = self._json("summary.json")
        if check and self.returncode != 0:
            raise SwarmError(f"swarm run exited with {self.returncode}; log:\n{self.log()[-4000:]}")
        return self.summary

    def leftovers(self):
        """What the run left behind that it should not have: living child processes (from
        `run.json`) and the domain's files under /dev/shm. Empty after a clean stop."""
        rec = self._json("run.json") or {}
        alive = [f"{c.get('name')} (pid {c.get('pid')})" for c in rec.get("children", []) if _alive(int(c.get("pid", 0)))]
        if self._proc is not None and self._proc.poll() is None:
            alive.append(f"swarm run (pid {self._proc.pid})")
        return alive + domain_files(self.domain)

    # results ---------------------------------------------------------------------------------

    def _json(self, name):
        try:
            return json.loads((self.run_dir / name).read_text())
        except (OSError, ValueError):
            return None

    def live_summary(self):
        """The summary so far: `summary.json` once the run ended, else the world's snapshot
        `summary.partial.json` (written every 0.5 s of wall time once it steps); None before."""
        return self._json("summary.json") or self._json("summary.partial.json")

    def stats(self, process=None):
        """`stats.json` (wall time, fault counters, every process's statistics), or one
        process's (`"world"`, `"robot_agent-0"`) from `stats/<process>.json`."""
        return self._json("stats.json") if process is None else self._json(f"stats/{process}.json")

    def events(self):
        """`events.json`: the run's fault events (agent_died, stream_silent, fallback, ...)."""
        return self._json("events.json") or []

    def latency(self):
        """`latency.json`: the latency report (end_to_end, ... in µs)."""
        return self._json("latency.json")

    def check(self, expr: str):
        """`--expect`'s verdict on this finished run (`swarm report RUN_DIR --expect EXPR`, the
        same evaluator and field names: summary fields, `end_to_end.p99_us`, `faults.*`): a list
        of dicts {field, op, value, actual, holds}."""
        p = subprocess.run(
            [self.swarm, "report", str(self.run_dir), "--expect", expr, "--json"], capture_output=True, text=True
        )
        try:
            return json.loads(p.stdout)["expectations"]
        except (ValueError, KeyError):
            raise SwarmError(f"swarm report --expect {expr!r}: {p.stderr.strip() or p.stdout.strip()}") from None

    def expect(self, expr: str) -> None:
        """Raises AssertionError naming each expectation of `expr` that does not hold."""
        failed = [c for c in self.check(expr) if not c["holds"]]
        if failed:
            raise AssertionError(
                "; ".join(f"{c['field']} is {c['actual']}, expected {c['op']} {c['value']}" for c in failed)
            )
