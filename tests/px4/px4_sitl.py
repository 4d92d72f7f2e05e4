"""A thin wrapper around the shared PX4 SITL launcher (`../shared/px4_sitl/run.sh`) for tests.

`Px4Sitl(n, workdir, ...)` starts n real PX4 SIH quadrotors through the shared `run.sh`, waits for
its "# ready" line, parses the per-vehicle lines (system id, MAVSDK URL, home, pid, log) and stops
them with SIGTERM (PX4 exits cleanly; run.sh kills what is left after 10 s).

The shared package as unpacked on this machine has its `bin/px4-*` module symlinks turned into
3-byte text files ("px4", not executable): PX4's start-up script then fails with
`px4-param: Permission denied`. The wrapper therefore assembles a launch folder in the work dir
that uses the shared files read-only — `run.sh`, `etc/`, `bin/px4`, `bin/px4-alias.sh` — and
remakes the module links (`bin/px4-<module> -> px4`). Nothing in `../shared` is changed.

Errors are `Px4SitlError` with a message that says what to do (shared folder missing, instance
locks or fixed ports held by another program, a PX4 that did not start).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import signal
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

from sim_harness.ports import udp_port_free

REPO = Path(__file__).resolve().parents[2]
#: `<repo>/../shared/px4_sitl`; DRONEPAINT_PX4_SITL points elsewhere (another PX4 SITL package
#: with the same run.sh interface)
SHARED_PX4 = Path(os.environ.get("DRONEPAINT_PX4_SITL", REPO.parent / "shared" / "px4_sitl"))
READY_TIMEOUT_S = 120.0
_VEHICLE_RE = re.compile(
    r"vehicle (\d+)\s+sysid (\d+)\s+mavsdk (\S+)\s+qgc udp:(\d+)\s+home ([-\d.]+),([-\d.]+),"
    r"([-\d.]+)\s+pid (\d+)\s+log (\S+)")


class Px4SitlError(RuntimeError):
    """The real PX4 SITL could not be started or is not installed."""


@dataclass(frozen=True)
class Px4Instance:
    """One running PX4 instance as run.sh reported it (instance = vehicle index 1..9)."""

    instance: int
    system_id: int
    mavsdk_url: str
    gcs_port: int
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    pid: int
    log_path: Path

    @property
    def api_port(self) -> int:
        """The port PX4 sends its API/offboard traffic to (`dronepaint fly --ports`)."""
        return 14540 + self.instance

    @property
    def truth_port(self) -> int:
        """SIH ground truth (HIL_STATE_QUATERNION, 25 Hz) goes to this UDP port."""
        return 19410 + self.instance


def require_shared_px4() -> Path:
    """The shared PX4 SITL package, or a Px4SitlError saying it is missing (the tier fails)."""
    shared = SHARED_PX4
    if not ((shared / "run.sh").is_file() and (shared / "bin" / "px4").is_file()):
        raise Px4SitlError(
            f"real PX4 SITL missing: {shared} must hold run.sh and bin/px4 (see "
            "../shared/px4_sitl/README.md); the px4 test tier cannot run without it")
    return shared


def launch_folder(dest: Path) -> Path:
    """A launch folder using the shared package read-only, with working module links."""
    shared = require_shared_px4()
    bin_dir = dest / "bin"
    bin_dir.mkdir(parents=True, exist_ok=True)
    for name in ("run.sh", "etc"):
        _link(dest / name, shared / name)
    for module in sorted((shared / "bin").glob("px4*")):
        if module.name in ("px4", "px4-alias.sh"):
            _link(bin_dir / module.name, module)
        else:
            _link(bin_dir / module.name, Path("px4"))
    return dest


def _link(path: Path, target: Path) -> None:
    if not path.is_symlink():
        path.symlink_to(target)


def check_free(n: int) -> None:
    """Px4SitlError naming what holds an instance lock or a fixed PX4 port (1..n)."""
    for i in range(1, n + 1):
        lock = Path(f"/tmp/px4_lock-{i}")
        if lock.exists() and _locked(lock):
            raise Px4SitlError(
                f"PX4 instance {i} is already running on this machine ({lock} is locked): "
                "another run.sh holds the fixed SITL ports; stop it and re-run the px4 tier")
        for port in (14580 + i, 18570 + i, 19450 + i, 14540 + i, 19410 + i):
            if not udp_port_free(port):
                raise Px4SitlError(
                    f"UDP port {port} (PX4 instance {i}'s fixed SITL port) is taken by another "
                    "program on this machine; free it and re-run the px4 tier")


def _locked(lock: Path) -> bool:
    inode = lock.stat().st_ino
    locks = Path("/proc/locks").read_text()
    return re.search(rf"POSIX\s+ADVISORY\s+WRITE\s+\d+\s+[0-9a-f]+:[0-9a-f]+:{inode}\s",
                     locks) is not None


class Px4Sitl:
    """n real PX4 SIH quads via the shared run.sh; a context manager (SIGTERM at exit)."""

    def __init__(self, n: int, workdir: Path, *, plan_dir: Path | None = None,
                 homes: str | None = None, noise: str = "rtk",
                 params: dict[str, float] | None = None) -> None:
        self.n, self.workdir = n, Path(workdir)
        self.args = [str(n), "--noise", noise]
        if plan_dir is not None:
            self.args += ["--plan", str(plan_dir)]
        elif homes is not None:
            self.args += ["--homes", homes]
        self.params = dict(params or {})
        self.instances: list[Px4Instance] = []
        self.output: list[str] = []
        self._proc: subprocess.Popen | None = None
        self._ready = threading.Event()

    def start(self, timeout_s: float = READY_TIMEOUT_S) -> list[Px4Instance]:
        check_free(self.n)
        pkg = launch_folder(self.workdir / "pkg")
        env = dict(os.environ, PX4_SITL_WORKDIR=str(self.workdir / "px4"))
        env.update({f"PX4_PARAM_{k}": _fmt(v) for k, v in self.params.items()})
        self._proc = subprocess.Popen(
            ["bash", str(pkg / "run.sh"), *self.args], env=env, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        atexit.register(self.stop)  # also when the test process ends without teardown
        threading.Thread(target=self._read, daemon=True).start()
        if not self._ready.wait(timeout_s) or len(self.instances) != self.n:
            tail = "\n".join(self.output[-20:])
            self.stop()
            raise Px4SitlError(f"PX4 SITL ({' '.join(self.args)}) not ready after "
                               f"{timeout_s:.0f} s; run.sh said:\n{tail}")
        return self.instances

    def _read(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for line in self._proc.stdout:
            self.output.append(line.rstrip())
            m = _VEHICLE_RE.match(line.strip())
            if m:
                g = m.groups()
                self.instances.append(Px4Instance(
                    int(g[0]), int(g[1]), g[2], int(g[3]), float(g[4]), float(g[5]),
                    float(g[6]), int(g[7]), Path(g[8])))
            if line.startswith("# ready"):
                self._ready.set()
        self._ready.set()  # run.sh ended (failed start): wake the waiter

    def kill_instance(self, instance: int) -> None:
        """SIGKILL one PX4 process (a vehicle lost mid-show)."""
        os.kill(self.instances[instance - 1].pid, signal.SIGKILL)

    def stop(self, timeout_s: float = 20.0) -> None:
        proc, self._proc = self._proc, None
        if proc is None or proc.poll() is not None:
            return
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)

    def log_text(self, instance: int) -> str:
        return self.instances[instance - 1].log_path.read_text(errors="replace")

    def __enter__(self) -> Px4Sitl:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))
