"""The MHPC's QP solved in a worker process, in parallel with the simulation.

A controller needs time to compute its command: on the robot the command
computed from the state sampled at t reaches the actuators some time later.
With ``Mhpc.compute_delay`` > 0 the MhpcController models that delay (it
samples at t and applies at t + compute_delay). With ``worker_process:
true`` it also uses the delay: the QP of the tick is solved in a separate
process while the simulation advances from t to t + compute_delay, so the
plant and the controller run on two cores as they do on the real robot (the
physics there is the world itself). The commands are the same as with the
delay solved in-process (the worker holds the same QP, built from the same
parameters, and sees the same sequence of ticks); the tests check it.

Protocol, over a ``multiprocessing.connection.Connection`` (first the pickled
``(params, config, transmission)``, then bytes of float64 arrays):

* request: ``[seq, x (nq + nv), reference]``;
* reply: ``[seq] + SOLUTION`` (see :data:`SOLUTION_FIELDS`), or ``b"E"``
  and the worker's traceback text if building or solving raised (a float64
  message never starts with that byte: seq is a small integer, whose lowest
  byte is zero).

The worker is a fresh interpreter (``python -m
bruce_drake.systems.mhpc_worker FD``, no fork of a process that may hold
threads such as Meshcat's, and no re-import of the caller's main script as
multiprocessing's spawn would do) talking over a socket pair; it exits when
its end closes, and :meth:`MhpcWorker.close` (also run when the owner is
garbage collected or the interpreter exits) ends it.
"""

import os
import socket
import subprocess
import sys
import time
import traceback
import weakref
from multiprocessing.connection import Connection

import numpy as np

from bruce_drake.models.joints import NUM_CONTACTS, NUM_JOINTS

# The fields a solved tick hands back, in order, with their sizes.
SOLUTION_FIELDS = (
    ("ok", 1), ("iterations", 1), ("cost", 1), ("time_dynamics", 1), ("time_assembly", 1),
    ("time_update", 1), ("time_solve", 1), ("time_total", 1),
    ("tau", NUM_JOINTS), ("qdd_joints", NUM_JOINTS), ("F", 3 * NUM_CONTACTS),
)
SOLUTION_SIZE = sum(n for _, n in SOLUTION_FIELDS)


def pack_solution(sol: dict, joint_v: slice) -> np.ndarray:
    """The fields of :data:`SOLUTION_FIELDS` from an ``MhpcQp.solve`` result
    (``joint_v``: the joints' columns of qdd). Unsolved ticks carry NaN."""
    out = np.full(SOLUTION_SIZE, np.nan)
    out[0] = 1.0 if sol["ok"] else 0.0
    out[1:8] = [sol["iterations"], sol["cost"], sol["time_dynamics"], sol["time_assembly"], sol["time_update"],
                sol["time_solve"], sol["time_total"]]
    if sol["ok"]:
        n = NUM_JOINTS
        out[8 : 8 + n] = sol["tau"]
        out[8 + n : 8 + 2 * n] = sol["qdd"][joint_v]
        out[8 + 2 * n :] = sol["F"]
    return out


def unpack_solution(v: np.ndarray) -> dict:
    sol, i = {}, 0
    for name, n in SOLUTION_FIELDS:
        sol[name] = v[i] if n == 1 else v[i : i + n]
        i += n
    sol["ok"] = bool(sol["ok"] == 1.0)
    sol["iterations"] = int(sol["iterations"]) if np.isfinite(sol["iterations"]) else 0
    return sol


# Between ticks the worker polls for its next request for up to SPIN_S
# before it blocks: a process that sleeps between ticks wakes into cold
# caches and an idle core, which on this VM doubled its solve time and added
# a wake-up latency to every reply. The owner polls the same way for the reply.
SPIN_S = 0.05


def _await(conn, spin_s: float, timeout: float | None = None) -> bool:
    """True once ``conn`` has data: polled for ``spin_s``, then waited for
    (at most ``timeout`` s in all; None: no limit)."""
    start = time.perf_counter()
    while time.perf_counter() - start < spin_s:
        if conn.poll(0):
            return True
        os.sched_yield()  # on a busy machine, let whatever else is runnable have the core
    if timeout is None:
        return conn.poll(None)
    return conn.poll(max(timeout - (time.perf_counter() - start), 0.0))


def _serve(conn):
    """The worker's loop: build the QP once, then solve every request."""
    try:
        params, config, transmission = conn.recv()
        from bruce_drake.models.description import make_bruce_plant
        from bruce_drake.systems.mhpc import MhpcQp

        qp = MhpcQp(make_bruce_plant(params), config, transmission)
        nx = qp.nq + qp.nv
        conn.send_bytes(np.array([-1.0]).tobytes())  # ready
    except Exception:  # noqa: BLE001 -- reported to the owner, who falls back
        conn.send_bytes(b"E" + traceback.format_exc().encode())
        return
    while True:
        try:
            _await(conn, SPIN_S)
            request = np.frombuffer(conn.recv_bytes(), dtype=float)
        except (EOFError, OSError):
            return  # the owner closed the pipe
        try:
            reply = np.concatenate([request[:1], pack_solution(qp.solve(request[1 : 1 + nx], request[1 + nx :]),
                                                               qp.js)]).tobytes()
        except Exception:  # noqa: BLE001 -- reported to the owner, who falls back
            reply = b"E" + traceback.format_exc().encode()
        try:
            conn.send_bytes(reply)
        except OSError:
            return  # the owner closed the pipe with this tick in flight (the end of a run)


def _shutdown(process, conn):
    try:
        conn.close()
    finally:
        try:
            process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=2.0)


class WorkerLost(RuntimeError):
    """The worker died, hung past its timeout, or raised."""


class MhpcWorker:
    """A child process holding an MhpcQp; one request in flight at a time.

    ``submit(x, ref)`` sends a tick and returns at once; ``result()`` waits
    (at most ``timeout`` s) for its reply and returns the solution dict
    (:func:`unpack_solution`). Any failure raises :class:`WorkerLost`, after
    which the worker is gone for good (``alive`` is False): the owner falls
    back to its safe command rather than to a worker in an unknown state.
    """

    def __init__(self, params, config, transmission=None, timeout: float = 5.0, startup_timeout: float = 120.0):
        parent_sock, child_sock = socket.socketpair()
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")  # small dense algebra: one core
        fd = child_sock.fileno()
        self.process = subprocess.Popen([sys.executable, "-m", "bruce_drake.systems.mhpc_worker", str(fd)],
                                        pass_fds=(fd,), env=env, stdin=subprocess.DEVNULL)
        child_sock.close()
        self._conn = Connection(parent_sock.detach())
        self._conn.send((params, config, transmission))
        self.timeout, self._startup_timeout = timeout, startup_timeout
        self._ready = False
        self._seq = 0
        self._in_flight = None
        self.alive = True
        self.error = ""
        self._finalizer = weakref.finalize(self, _shutdown, self.process, self._conn)

    def _fail(self, why: str):
        self.alive = False
        self.error = why
        self._finalizer()
        raise WorkerLost(why)

    def _receive(self, timeout: float) -> np.ndarray:
        try:
            if not _await(self._conn, min(SPIN_S, timeout), timeout):
                self._fail(f"MHPC worker gave no reply within {timeout:g} s")
            message = self._conn.recv_bytes()
        except (EOFError, OSError) as e:
            self._fail(f"MHPC worker lost: {e!r} (exit code {self.process.poll()})")
        if message[:1] == b"E":
            self._fail("MHPC worker raised:\n" + message[1:].decode(errors="replace"))
        if not message or len(message) % 8:
            self._fail(f"MHPC worker: malformed reply of {len(message)} bytes")
        return np.frombuffer(message, dtype=float)

    def submit(self, x: np.ndarray, ref: np.ndarray):
        if not self.alive:
            raise WorkerLost(self.error)
        if self._in_flight is not None:
            raise RuntimeError("MhpcWorker.submit: the previous tick's result was not collected")
        if not self._ready:
            head = self._receive(self._startup_timeout)
            if head[0] != -1.0:
                self._fail(f"MHPC worker: unexpected first message {head[:3]}")
            self._ready = True
        self._seq += 1
        try:
            self._conn.send_bytes(np.concatenate([[float(self._seq)], x, ref]).tobytes())
        except (EOFError, OSError) as e:
            self._fail(f"MHPC worker lost: {e!r} (exit code {self.process.poll()})")
        self._in_flight = self._seq

    def result(self) -> dict:
        if not self.alive:
            raise WorkerLost(self.error)
        if self._in_flight is None:
            raise RuntimeError("MhpcWorker.result: no tick submitted")
        seq, self._in_flight = self._in_flight, None
        reply = self._receive(self.timeout)
        if reply[0] != seq or len(reply) != 1 + SOLUTION_SIZE:
            self._fail(f"MHPC worker: reply out of sequence (got {reply[0]:g}, expected {seq})")
        return unpack_solution(reply[1:])

    def close(self):
        self.alive = False
        self._finalizer()


if __name__ == "__main__":
    _serve(Connection(int(sys.argv[1])))
