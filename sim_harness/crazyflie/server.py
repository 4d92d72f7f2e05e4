"""Simulated Crazyflies on UDP: one socket per drone plus an optional broadcast socket.

Drone i listens on `ports[i]` (the CLI uses base_port + i, CrazySim's 19850 + i by default) at
`host`; stock cflib reaches it with the URI `udp://HOST:PORT` and finds it with its scan (the
0xFF probe, answered without changing who the drone's client is). Framing: `crtp.py`. Replies and
log packets go to the address that sent the drone's last packet. The broadcast socket (if any)
plays the role of the radio's broadcast address: every packet it receives goes to all drones,
unanswered (group masks select who acts); it is never answered, so a scan does not list it.
One worker thread runs a selector over the sockets and steps all drones' physics every `dt_s` of
the injected clock (catching up at most `max_lag_s`; simulated time then lags wall time).
`lock` guards the drones' state: hold it when reading them from another thread, or use
`snapshot()`. `wait_step(timeout_s)` blocks until the next physics step (used by the mocap feed).
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.vehicle import SimCrazyflie
from sim_harness.errors import SimConfigError


class CrazyflieSimServer:
    def __init__(
        self,
        ports: Sequence[int],
        *,
        host: str = "127.0.0.1",
        broadcast_port: int | None = None,
        start_positions_m: Sequence[Sequence[float]] | None = None,
        names: Sequence[str] | None = None,
        dt_s: float = 0.01,
        clock: Callable[[], float] = time.monotonic,
        seed: int = 0,
        gust_std_m_s2: float = 0.0,
        max_lag_s: float = 0.25,
    ) -> None:
        if not ports:
            raise SimConfigError("CrazyflieSimServer needs at least one port")
        all_ports = [*ports, *([] if broadcast_port is None else [broadcast_port])]
        if len(set(all_ports)) != len(all_ports):
            raise SimConfigError(f"ports must be distinct: {all_ports}")
        n = len(ports)
        if start_positions_m is None:
            start_positions_m = [(0.5 * i, 0.0, 0.0) for i in range(n)]
        if len(start_positions_m) != n:
            raise SimConfigError(f"{n} ports but {len(start_positions_m)} start positions")
        names = list(names) if names is not None else [f"cf{i + 1}" for i in range(n)]
        rngs = np.random.default_rng(seed).spawn(n)
        self.host = host
        self.ports = list(ports)
        self.broadcast_port = broadcast_port
        self.dt_s = dt_s
        self._clock = clock
        self._max_lag_s = max_lag_s
        self.vehicles = [
            SimCrazyflie(names[i], start_pos_m=start_positions_m[i], rng=rngs[i],
                         gust_std_m_s2=gust_std_m_s2)
            for i in range(n)
        ]  # fmt: skip
        self.lock = threading.RLock()
        self._step_cond = threading.Condition(self.lock)
        self._steps = 0
        self._clients: list[tuple[str, int] | None] = [None] * n
        self._sel = selectors.DefaultSelector()
        self._socks: list[socket.socket] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    @property
    def uris(self) -> list[str]:
        return [f"udp://{self.host}:{p}" for p in self.ports]

    @property
    def broadcast_uri(self) -> str | None:
        return None if self.broadcast_port is None else f"udp://{self.host}:{self.broadcast_port}"

    def start(self) -> CrazyflieSimServer:
        try:
            for i, port in enumerate(self.ports):
                self._bind(port, i)
            if self.broadcast_port is not None:
                self._bind(self.broadcast_port, -1)
        except OSError as exc:
            self.close()
            msg = f"cannot bind simulated Crazyflie ports on {self.host}: {exc}"
            raise SimConfigError(msg) from exc
        self._thread = threading.Thread(target=self._run, name="cf-sim", daemon=True)
        self._thread.start()
        return self

    def _bind(self, port: int, index: int) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((self.host, port))
        s.setblocking(False)
        self._socks.append(s)
        self._sel.register(s, selectors.EVENT_READ, index)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        for s in self._socks:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(s)
            s.close()
        self._socks.clear()

    def __enter__(self) -> CrazyflieSimServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ----- observation -----
    def snapshot(self) -> list[dict]:
        with self.lock:
            return [
                {"name": v.name, "t_s": v.t_s, "pos_m": v.pos_m, "vel_m_s": v.vel_m_s,
                 "flying": v.flying, "motors_on": v.motors_on, "ring": v.ring_color(),
                 "locked": v.locked}
                for v in self.vehicles
            ]  # fmt: skip

    def wait_step(self, timeout_s: float) -> bool:
        """Block until the next physics step; False on timeout."""
        with self._step_cond:
            n = self._steps
            return self._step_cond.wait_for(lambda: self._steps != n, timeout=timeout_s)

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Evaluate `predicate` (under the lock) after every step until it holds or times out."""
        with self._step_cond:
            return self._step_cond.wait_for(predicate, timeout=timeout_s)

    # ----- worker -----
    def _send(self, index: int, packets: list[crtp.Packet]) -> None:
        addr = self._clients[index]
        if addr is None or not packets:
            return
        sock = self._socks[index]
        for pk in packets:
            try:
                sock.sendto(crtp.encode(pk), addr)
            except OSError:
                self._clients[index] = None
                return

    def _receive(self, sock: socket.socket, index: int) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(1024)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from a closed client
                continue
            if crtp.is_probe(data):  # cflib's scan: answer the prober, keep the client
                if index >= 0:
                    with contextlib.suppress(OSError):
                        sock.sendto(crtp.NULL_PACKET, addr)
                continue
            pk = crtp.decode(data)
            if pk is None:
                continue
            if index < 0:  # broadcast: no replies, no link state
                with self.lock:
                    for v in self.vehicles:
                        v.handle(pk)
                continue
            self._clients[index] = addr
            with self.lock:
                replies = self.vehicles[index].handle(pk)
            self._send(index, replies)

    def _step_all(self) -> None:
        with self._step_cond:
            outs = [v.step(self.dt_s) for v in self.vehicles]
            self._steps += 1
            self._step_cond.notify_all()
        for i, out in enumerate(outs):
            self._send(i, out)

    def _run(self) -> None:
        try:
            next_t = self._clock()
            while not self._stop.is_set():
                now = self._clock()
                if now - next_t > self._max_lag_s:
                    next_t = now - self._max_lag_s
                while next_t <= now:
                    self._step_all()
                    next_t += self.dt_s
                timeout = max(0.0, next_t - self._clock())
                for key, _ in self._sel.select(timeout):
                    self._receive(key.fileobj, key.data)  # type: ignore[arg-type]
        except BaseException as exc:  # recorded for the owner; the thread must not die silently
            self.error = exc
            raise
