"""Execution: run a study's missing runs on Ray (default) or serially, writing each result.

Runs are independent and seeded by their spec only, so results are identical on either
backend and any number of workers. One driver writes a results folder at a time (it holds
the folder's lock, :class:`tamerbench.harness.results.Lock`). It verifies the files already there
(a bad one is moved to ``set-aside/`` and its runs are run again), then writes finished runs
in part files of a few seconds of results each, atomically; a run held by a verified file
is never redone, so ``resume`` (after Ctrl-C, a failure, a full disk or a lost node) runs
exactly the missing ones.

Serial: runs execute one after another in a child process (:mod:`tamerbench.harness.child`),
so Ctrl-C stops a long run at once (the driver kills the child) and a crash of the engine
fails one run, not the study.

Ray: without an address (``--address`` or ``$RAY_ADDRESS``) a local instance with
``workers`` (default: all) CPUs is started and shut down afterwards; a watchdog process
kills what is left of it if the driver dies. With an address, the driver first checks that
a Ray head answers there, then connects; the nodes must have the package installed. Runs
are grouped into tasks of a few seconds (estimated from episodes x step cap). A task whose
worker dies is retried by Ray (``MAX_RETRIES``).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import resource
import socket
import subprocess
import sys
import time
import traceback
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tamerbench.base.errors import UserError
from tamerbench.harness import child as serial
from tamerbench.harness import results
from tamerbench.harness.child import EngineRun, Outcome, RunFn
from tamerbench.harness.progress import Progress
from tamerbench.harness.study import STEPS_PER_SECOND, Study, load_study, max_env_steps
from tamerbench.spec import RunSpec

Item = tuple[str, RunSpec]  # (run_id, spec)

BACKENDS = ("ray", "serial")
MAX_RETRIES = 3
TASK_SECONDS = 4.0
TASKS_PER_SLOT = 4
HEAD_TIMEOUT = 3.0
SERIAL_AHEAD = 16
#: Smallest file-size limit (bytes) under which a local Ray instance is still started.
RAY_MIN_FSIZE = 256 * 2**20


class StudyFailed(Exception):
    """Some runs raised; every other run was written.

    Attributes:
        failures: ``{"run_id", "condition", "error"}`` per failed run (error: a traceback).
    """

    def __init__(self, failures: list[dict[str, str]], total: int) -> None:
        self.failures = failures
        last = failures[0]["error"].strip().splitlines()[-1]
        super().__init__(f"{len(failures)} of {total} runs failed (first: {failures[0]['run_id']}"
                         f" {failures[0]['condition']!r}: {last}); --resume retries them")


class RunError(Exception):
    """The study could not go on (results cannot be written, Ray cannot start): exit 1."""


# --- work in a worker (or in the serial child) -------------------------------------------------

def default_run_fn() -> RunFn:
    """The engine's run function (:class:`EngineRun`)."""
    return EngineRun()


def run_batch(specs: Sequence[RunSpec], run_fn: RunFn | None = None,
              run_ids: Sequence[str] | None = None) -> list[Outcome]:
    """Run specs one after another; each gives ``(run_id, arrays, None)`` or ``(id, None, tb)``."""
    fn = run_fn or default_run_fn()
    ids = run_ids if run_ids is not None else [s.run_id for s in specs]
    out: list[Outcome] = []
    for run_id, spec in zip(ids, specs, strict=True):
        try:
            arrays = {k: np.asarray(v) for k, v in fn(spec).items()}
        except Exception:
            out.append((run_id, None, traceback.format_exc()))
            continue
        out.append(_checked((run_id, arrays, None)))
    return out


def batches(specs: Sequence[RunSpec], slots: int, task_seconds: float = TASK_SECONDS,
            speed: float | None = None) -> list[list[RunSpec]]:
    """Group runs, in order, into tasks of about ``task_seconds`` of estimated work.

    Cost is estimated as :func:`~tamerbench.harness.study.max_env_steps` / ``speed``, by default
    the run's task's measured speed (:data:`tamerbench.harness.study.STEPS_PER_SECOND`). A task
    holds at most ``len(specs) / (TASKS_PER_SLOT * slots)`` runs, so small studies still
    spread over every slot.
    """
    return [[specs[i] for i in g] for g in _groups(_costs(specs, speed), slots, task_seconds)]


def _costs(specs: Iterable[RunSpec], speed: float | None = None) -> list[float]:
    """Estimated seconds of each run on one core: its step bound over its task's speed."""
    return [max_env_steps(s) / (speed or STEPS_PER_SECOND[s.task]) for s in specs]


def _groups(costs: Sequence[float], slots: int, task_seconds: float) -> list[list[int]]:
    cap = max(1, math.ceil(len(costs) / (TASKS_PER_SLOT * max(slots, 1))))
    out: list[list[int]] = []
    cost = 0.0
    for i, c in enumerate(costs):
        if not out or len(out[-1]) >= cap or cost + c > task_seconds:
            out.append([])
            cost = 0.0
        out[-1].append(i)
        cost += c
    return out


# --- collecting results ------------------------------------------------------------------------

class _Sink:
    """Hands outcomes to the store, counts progress and collects failures."""

    def __init__(self, store: results.Store, items: Sequence[Item], prog: Progress) -> None:
        self.store, self.prog = store, prog
        self.specs = dict(items)
        self.failures: list[dict[str, str]] = []

    def take(self, outcomes: Sequence[Outcome]) -> None:
        """Buffer every successful run for writing and record the failures."""
        for run_id, arrays, error in outcomes:
            if error is not None or arrays is None:
                self.fail(run_id, error or "no result")
                continue
            self.store.add(run_id, arrays)
            self.prog.update(1, int(np.sum(arrays["steps"])))

    def fail(self, run_id: str, error: str) -> None:
        """Record one failed run."""
        self.failures.append({"run_id": run_id, "condition": self.specs[run_id].condition,
                              "error": error})
        self.prog.update(1)

    def tick(self) -> None:
        """Write a part if one is due; redraw progress."""
        self.store.flush(force=False)
        self.prog.tick()


# --- serial: a child process -------------------------------------------------------------------

def _run_serial(items: list[Item], sink: _Sink, child: serial.Child,
                ahead: int = SERIAL_AHEAD) -> None:
    """Run every spec in ``child``, handing each result to the sink as it comes.

    Up to ``ahead`` specs are queued at the child, so it never waits for the driver. The
    child answers in order; if it dies, the run it was on fails and the rest are re-sent to
    it restarted. Arrays that fail ``results.check_arrays`` make a failed run, as in a Ray
    worker. The child is closed at the end (at once on Ctrl-C, killing a busy one).
    """
    queue, sent = deque(items), deque()
    try:
        while queue or sent:
            while queue and len(sent) < ahead:
                sent.append(queue.popleft())
                child.send(sent[-1])
            outcome = child.receive(sink.tick)
            run_id, _ = sent.popleft()
            if isinstance(outcome, str):
                sink.take([(run_id, None, outcome)])
                queue.extendleft(reversed(sent))
                sent.clear()
                continue
            assert outcome[0] == run_id, "the child answers in order"
            sink.take([_checked(outcome)])
    finally:
        child.close()


def _checked(outcome: Outcome) -> Outcome:
    """``outcome``, or a failed run if its arrays fail ``results.check_arrays``.

    The one check of a run's arrays: in a Ray worker (:func:`run_batch`) and, for the
    serial child, which does not import the results store, in the driver.
    """
    run_id, arrays, error = outcome
    if error is None and arrays is not None:
        try:
            results.check_arrays(arrays)
        except Exception:
            return run_id, None, traceback.format_exc()
    return outcome


# --- Ray ---------------------------------------------------------------------------------------

@functools.cache
def _remote_batch() -> Any:
    """:func:`run_batch` as a Ray remote function (one CPU, retried if its worker dies)."""
    import ray

    return ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(run_batch)


def _split(address: str) -> tuple[str, int] | None:
    host, sep, port = address.rpartition(":")
    return (host.strip("[]"), int(port)) if sep and port.isdigit() and host else None


HEAD_HINT = "give the address printed by `ray start --head` (see docs/cluster.md)"
GCS_CALL = "/ray.rpc.NodeInfoGcsService/GetClusterId"
H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
H2_MAX_FRAME = 16384  # SETTINGS_MAX_FRAME_SIZE we announce (the default): larger is an error
H2_DATA, H2_HEADERS, H2_RST_STREAM, H2_SETTINGS, H2_PING, H2_GOAWAY, H2_WINDOW_UPDATE = \
    0, 1, 3, 4, 6, 7, 8
H2_END_STREAM, H2_ACK, H2_END_HEADERS, H2_PADDED = 0x1, 0x1, 0x4, 0x8


class _NotHead(Exception):
    """What answered at the address, when it is not a Ray GCS (one phrase)."""


def _frame(kind: int, flags: int, stream: int, payload: bytes = b"") -> bytes:
    return len(payload).to_bytes(3, "big") + bytes([kind, flags]) + stream.to_bytes(4, "big") \
        + payload


def _hpack_int(value: int, prefix: int = 7) -> bytes:
    """An HPACK integer with a ``prefix``-bit prefix and the high bits 0 (RFC 7541 5.1)."""
    top = (1 << prefix) - 1
    if value < top:
        return bytes([value])
    out, value = bytearray([top]), value - top
    while value >= 128:
        out.append(value % 128 + 128)
        value //= 128
    return bytes(out) + bytes([value])


def _hpack(headers: Sequence[tuple[str, str]]) -> bytes:
    """A header block of literals without indexing, new names, no Huffman (RFC 7541 6.2.2)."""
    block = bytearray()
    for name, value in headers:
        raw_name, raw_value = name.encode(), value.encode()
        block += b"\0" + _hpack_int(len(raw_name)) + raw_name
        block += _hpack_int(len(raw_value)) + raw_value
    return bytes(block)


class _H2:
    """The client side of one HTTP/2 connection, every wait bounded by ``deadline``."""

    def __init__(self, sock: socket.socket, timeout: float, deadline: float) -> None:
        self.sock, self.timeout, self.deadline, self.seen = sock, timeout, deadline, b""

    def recv(self, n: int) -> bytes:
        """Exactly ``n`` bytes, or fewer if the peer closes or the deadline passes."""
        data = b""
        while len(data) < n and time.monotonic() < self.deadline:
            # short waits: Ctrl-C is handled between them even where recv is not interrupted
            self.sock.settimeout(max(0.01, min(0.2, self.deadline - time.monotonic())))
            try:
                chunk = self.sock.recv(n - len(data))
            except TimeoutError:
                continue
            except OSError:
                break
            if not chunk:
                break
            data += chunk
            if len(self.seen) < 16:
                self.seen += chunk[:16 - len(self.seen)]
        return data

    def frame(self, first: bool = False) -> tuple[int, int, int, bytes] | None:
        """The next frame ``(type, flags, stream, payload)``; None if closed or late.

        The ``first`` frame of the server must be its SETTINGS, else :class:`_NotHead`.
        """
        head = self.recv(9)
        if first and (len(head) < 9 or head[3] != H2_SETTINGS or head[4] & H2_ACK
                      or head[5:9] != b"\0\0\0\0"):
            if self.seen:  # a little more of what it said, for the message
                self.deadline = min(self.deadline, time.monotonic() + 0.2)
                self.recv(16 - len(self.seen))
            raise _NotHead("it accepts TCP connections but gave no answer to an HTTP/2 "
                           "connection preface" if not self.seen else "it does not speak "
                           f"HTTP/2: it answered {self.seen!r} to an HTTP/2 connection preface")
        if len(head) < 9:
            return None
        length = int.from_bytes(head[:3], "big")
        if length > H2_MAX_FRAME:
            raise _NotHead(f"it sent a frame of {length} bytes, more than HTTP/2 allows here")
        payload = self.recv(length)
        if len(payload) < length:
            return None
        return head[3], head[4], int.from_bytes(head[5:9], "big") & 0x7FFFFFFF, payload


def _handshake(h2: _H2) -> None:
    """Send the HTTP/2 preface; the server's first frame must be SETTINGS, which is acked."""
    h2.sock.sendall(H2_PREFACE + _frame(H2_SETTINGS, 0, 0))
    if h2.frame(first=True) is None:
        raise _NotHead("it speaks HTTP/2 but did not finish its SETTINGS frame")
    h2.sock.sendall(_frame(H2_SETTINGS, H2_ACK, 0))


def _unary(h2: _H2, authority: str, path: str, request: bytes,
           metadata: Sequence[tuple[str, str]]) -> bytes:
    """One unary gRPC call on stream 1 of a connection past its handshake: the reply message.

    Answers SETTINGS and PING, returns flow-control credit, and stops at the first whole
    message; raises :class:`_NotHead` if the call ends any other way.
    """
    call = path.rsplit("/", 1)[-1]
    headers = [(":method", "POST"), (":scheme", "http"), (":path", path),
               (":authority", authority), ("content-type", "application/grpc"),
               ("te", "trailers"), *metadata]
    h2.sock.sendall(_frame(H2_HEADERS, H2_END_HEADERS, 1, _hpack(headers))
                    + _frame(H2_DATA, H2_END_STREAM, 1,
                             b"\0" + len(request).to_bytes(4, "big") + request))
    body = b""
    while True:
        got = h2.frame()
        if got is None:
            raise _NotHead(f"it speaks HTTP/2 but sent no reply to {call}" + (
                " and closed the connection" if time.monotonic() < h2.deadline else
                f" within {h2.timeout:g} s"))
        kind, flags, stream, payload = got
        if kind == H2_SETTINGS and not flags & H2_ACK:
            h2.sock.sendall(_frame(H2_SETTINGS, H2_ACK, 0))
        elif kind == H2_PING and not flags & H2_ACK:
            h2.sock.sendall(_frame(H2_PING, H2_ACK, 0, payload))
        elif kind == H2_GOAWAY:
            code = int.from_bytes(payload[4:8], "big") if len(payload) >= 8 else -1
            raise _NotHead(f"it speaks HTTP/2 but closed the connection (GOAWAY, error code "
                           f"{code}) instead of answering {call}")
        elif stream != 1:
            continue  # WINDOW_UPDATE, PRIORITY, frames of other streams
        elif kind == H2_RST_STREAM:
            code = int.from_bytes(payload[:4], "big") if len(payload) >= 4 else -1
            raise _NotHead(f"it speaks HTTP/2 but reset the call {call} (error code {code})")
        elif kind == H2_DATA:
            if flags & H2_PADDED and payload:
                payload = payload[1:len(payload) - payload[0]]
            body += payload
            if len(payload) > 0:  # give back the credit, so a long reply is never stalled
                credit = len(payload).to_bytes(4, "big")
                h2.sock.sendall(_frame(H2_WINDOW_UPDATE, 0, 0, credit)
                                + _frame(H2_WINDOW_UPDATE, 0, 1, credit))
            size = int.from_bytes(body[1:5], "big") if len(body) >= 5 else 0
            if flags & H2_END_STREAM or body[:1] not in (b"", b"\0") or size > H2_MAX_FRAME \
                    or len(body) >= max(5, 5 + size):
                return body  # a whole message, or what cannot become one
        elif kind == H2_HEADERS and flags & H2_END_STREAM:
            if body:
                return body
            raise _NotHead(f"it speaks gRPC but answered {call} with an error status and no "
                           "reply (not a Ray GCS, another Ray version, or a GCS that wants "
                           "another authentication token)")


def _gcs_reply(body: bytes, reply_type: Any) -> Any:
    """The gRPC message in ``body`` parsed as ``reply_type``; raises :class:`_NotHead`."""
    from google.protobuf.message import DecodeError

    what = f"its reply to {GCS_CALL.rsplit('/', 1)[-1]} is not a Ray GCS's"
    if len(body) < 5 or body[0] != 0 or len(body) != 5 + int.from_bytes(body[1:5], "big"):
        raise _NotHead(f"{what} (not a gRPC message: {body[:16]!r})")
    reply = reply_type()
    try:
        reply.ParseFromString(body[5:])
    except DecodeError:
        raise _NotHead(f"{what} (not a {reply_type.__name__})") from None
    if not reply.cluster_id:
        raise _NotHead(f"{what} (no cluster id)")
    return reply


def _find_auto() -> str | None:
    """The GCS address Ray's ``auto`` picks on this machine (None: left to Ray)."""
    try:
        from ray._private.services import canonicalize_bootstrap_address
    except ImportError:  # a Ray without this helper: ray.init resolves "auto" itself
        return None
    try:
        return canonicalize_bootstrap_address("auto")
    except Exception as exc:  # noqa: BLE001 - Ray's reason, in one line
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UserError(f"--address auto: {reason}") from None


def check_head(address: str, timeout: float = HEAD_TIMEOUT) -> None:
    """Raise :class:`UserError` within about ``timeout`` s unless a Ray head answers there.

    ``HOST:PORT`` must accept a TCP connection, complete an HTTP/2 handshake, and answer
    one gRPC call of Ray's GCS, ``NodeInfoGcsService/GetClusterId``, with a reply holding
    a cluster id (sent with Ray's authentication token, if Ray has one). A closed port, a
    plain TCP server, a web server and any other gRPC server are refused, with what
    answered. The network waits add up to at most ``timeout``; Ray's generated modules are
    imported (about 1 s) only once the handshake has succeeded. ``auto`` is resolved as
    Ray resolves it (the last ``ray start`` on this machine, else a running GCS found
    here) and that address is checked; ``ray://`` (Ray Client) is refused, as the executor
    connects to the GCS as a driver (Ray Client needs ``ray[client]``, not installed).
    Reads wait at most 0.2 s at a time and the connection attempt is interruptible, so
    Ctrl-C works throughout.
    """
    if address.startswith("ray://"):
        raise UserError(f"--address {address!r}: Ray Client (ray://) addresses are not "
                        "supported; give the head's GCS address HOST:PORT printed by "
                        "`ray start --head` (see docs/cluster.md)")
    if address == "auto":
        found = _find_auto()
        if found is not None:
            try:
                check_head(found, timeout)
            except UserError as exc:
                raise UserError(f"--address auto found {exc}") from None
        return
    where = _split(address)
    if where is None:
        raise UserError(f"--address {address!r}: expected HOST:PORT (the head's GCS address "
                        "printed by `ray start --head`) or auto")
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection(where, timeout=timeout)
    except OSError as exc:
        raise UserError(f"cannot reach a Ray head at {address}: {exc}; {HEAD_HINT}") from None
    try:
        with sock:
            h2 = _H2(sock, timeout, deadline)
            _handshake(h2)
            started = time.monotonic()
            from ray._raylet import AuthenticationTokenLoader
            from ray.core.generated import gcs_service_pb2 as gcs

            token = AuthenticationTokenLoader.instance()
            metadata = list(token.get_token_for_http_header().items()) \
                if token.has_token() else []
            h2.deadline += time.monotonic() - started  # the import is not a network wait
            body = _unary(h2, address, GCS_CALL, gcs.GetClusterIdRequest().SerializeToString(),
                          metadata)
            _gcs_reply(body, gcs.GetClusterIdReply)
    except _NotHead as exc:
        raise UserError(f"{address} is not a Ray head: {exc}; {HEAD_HINT}") from None
    except OSError as exc:
        raise UserError(f"{address} is not a Ray head: the connection failed ({exc}); "
                        f"{HEAD_HINT}") from None


def _fsize_limit() -> int | None:
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else soft


def _start_local(workers: int | None) -> dict[str, Any]:
    """Start a private local Ray instance (raises :class:`RunError` with one line)."""
    import ray

    options: dict[str, Any] = dict(address="local", num_cpus=workers or os.cpu_count() or 1,
                                   include_dashboard=False, log_to_driver=False)
    limit = _fsize_limit()
    if limit is not None:
        if limit < RAY_MIN_FSIZE:
            raise RunError(f"a file-size limit (ulimit -f) of {limit} bytes is set; a local Ray "
                           f"instance needs files of at least {RAY_MIN_FSIZE >> 20} MiB (its "
                           "object store); raise the limit or use --backend serial")
        options["object_store_memory"] = min(limit // 2, 2 * 2**30)
    # a loaded machine can need more than Ray's default 30 s to register the local node
    os.environ.setdefault("RAY_raylet_start_wait_time_s", "120")
    try:
        ray.init(**options)
    except KeyboardInterrupt:
        ray.shutdown()
        raise
    except Exception as exc:  # noqa: BLE001 - any start-up failure becomes one line
        with contextlib.suppress(Exception):
            ray.shutdown()
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RunError(f"cannot start a local Ray instance: {first}; see "
                       "/tmp/ray/session_latest/logs, or use --backend serial") from None
    node = ray._private.worker._global_node  # noqa: SLF001 - the session folder to clean up
    return {"ray_session_dir": node.get_session_dir_path()} if node is not None else {}


WATCHDOG = """
import os, signal, sys, time
mark, driver = sys.argv[1], int(sys.argv[2])
if "session_" not in os.path.basename(mark):
    sys.exit(2)  # never act on a vague mark
sys.stdin.read()  # returns when the driver closes the pipe or exits, however it exits
time.sleep(2.0)   # let a normal shutdown finish first
def ours(pid):
    if pid in (os.getpid(), driver):
        return False
    try:
        if mark in open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="replace"):
            return True
        if not open(f"/proc/{pid}/comm").read().startswith("ray::"):
            return False
        return any(mark in os.readlink(f"/proc/{pid}/fd/{fd}")
                   for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False
for pid in [int(p) for p in os.listdir("/proc") if p.isdigit()]:
    if ours(pid):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""


def kill_ray_session(session_dir: str) -> None:
    """Kill the processes left by a local Ray session (Linux; never this process).

    A process belongs to the session if its command line names the session folder, or if
    it is a ``ray::`` process with a file open in that folder.
    """
    if sys.platform.startswith("linux") and session_dir:
        subprocess.run([sys.executable, "-c", WATCHDOG.replace("time.sleep(2.0)", ""),
                        session_dir, str(os.getpid())], input="", text=True, timeout=60,
                       check=False, capture_output=True)


def _watchdog(session_dir: str) -> subprocess.Popen | None:
    """A process that kills the local Ray session when this driver exits (Linux)."""
    if not sys.platform.startswith("linux") or not session_dir:
        return None
    return subprocess.Popen([sys.executable, "-c", WATCHDOG, session_dir, str(os.getpid())],
                            stdin=subprocess.PIPE, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@contextlib.contextmanager
def ray_session(workers: int | None, address: str | None,
                info: dict[str, Any] | None = None) -> Iterator[int]:
    """Connect to the cluster at ``address``, or start a local instance; yield slots.

    Slots is ``workers`` or the cluster's CPU count. A session this function opened is
    shut down on exit; one already open in the process is left alone. ``info`` receives
    ``ray_session_dir`` of a local instance (for cleaning up after a killed driver).
    """
    import ray

    opened, watchdog = not ray.is_initialized(), None
    if opened and address:
        check_head(address)
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise UserError(f"cannot connect to Ray at {address}: {exc}") from None
    elif opened:
        started = _start_local(workers)
        if info is not None:
            info.update(started)
        watchdog = _watchdog(started.get("ray_session_dir", ""))
    try:
        yield workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if opened:
            ray.shutdown()
        if watchdog is not None and watchdog.stdin is not None:
            watchdog.stdin.close()  # it cleans up whatever shutdown left, then exits


def _run_ray(groups: list[list[Item]], sink: _Sink, run_fn: RunFn | None,
             window: int) -> None:
    """Keep up to ``window`` tasks in flight; hand each task's runs to the sink."""
    import ray

    remote, fn = _remote_batch(), ray.put(run_fn) if run_fn is not None else None
    queue, flying = deque(groups), {}
    try:
        while queue or flying:
            while queue and len(flying) < window:
                group = queue.popleft()
                flying[remote.remote([s for _, s in group], fn, [r for r, _ in group])] = group
            ready, _ = ray.wait(list(flying), num_returns=1, timeout=1.0)
            for ref in ready:
                _collect(ref, flying.pop(ref), sink)
            sink.tick()
    except BaseException:
        for ref in flying:
            ray.cancel(ref, force=True)
        raise


def _collect(ref: Any, group: list[Item], sink: _Sink) -> None:
    """Hand a finished task's runs to the sink, or fail its runs if Ray gave up on it."""
    import ray

    try:
        outcomes = ray.get(ref)
    except ray.exceptions.RayError as exc:
        for run_id, _ in group:
            sink.fail(run_id, f"{type(exc).__name__}: {exc}")
        return
    sink.take(outcomes)


# --- the entry point ---------------------------------------------------------------------------

def _order(items: Sequence[Item]) -> list[Item]:
    """Replicate-major order, so an interrupted study has a few of every condition."""
    return sorted(items, key=lambda item: item[1].replicate)


def _check_options(backend: str, workers: int | None) -> None:
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")


def _say(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr)


def _prepare(store: results.Store, progress: bool) -> tuple[list[Item], dict[str, Any]]:
    """Under the lock: mark dead sessions, verify files, set aside bad ones; the runs to do."""
    dead = [s for s in store.manifest.get("sessions", []) if s.get("status") == "running"]
    for s in dead:
        ray_dir = s.get("ray_session_dir") or ""
        kill_ray_session(ray_dir)
        _say(progress, f"{store.root}: session {s.get('started')} (pid {s.get('pid', '?')}) "
                       "died without recording its end; marked as died"
                       + ("; leftover processes of its local Ray stopped" if ray_dir else ""))
    store.mark_dead_sessions()
    found = store.check()
    moved = results.set_aside(store.root, found.bad) if found.bad else []
    for m in moved:
        _say(True, f"{store.root}: {m['file']} fails verification ({m['reason']}); moved to "
                   f"{m['moved_to']}; its runs will be run again")
    if found.bad:
        store.check()
    pending = _order([(r, s) for r, s in zip(store.run_ids, store.study.specs, strict=True)
                      if not store.has(r)])
    return pending, {"set_aside": moved, "died_sessions": len(dead)} if moved or dead else {}


def run_study(study: Study, out_root: str | Path = "results", backend: str = "ray",
              workers: int | None = None, address: str | None = None, resume: bool = False,
              run_fn: RunFn | None = None, progress: bool = True, extend: bool = False) -> Path:
    """Run every run of ``study`` that has no verified result yet; return the results folder.

    Args:
        study: A loaded study (:func:`tamerbench.harness.study.load_study`).
        out_root: Results root; the study's folder is ``out_root/<study name>``.
        backend: ``"ray"`` or ``"serial"`` (a child process).
        workers: Ray slots: CPUs of a local instance, or at most this many tasks at once on
            a cluster. Default: all CPUs.
        address: Ray cluster address (default: ``$RAY_ADDRESS``, else a local instance).
        resume: Allow a folder that already holds some runs of this study; run the rest.
        extend: As ``resume``, and accept a folder of an earlier text of the study whose runs
            this text all contains (:func:`tamerbench.harness.results.open_store`).
        run_fn: The run function (default :func:`tamerbench.engine.loop.run`); it must be picklable.
        progress: Report progress on stderr.

    Raises:
        UserError: bad options, an address that is not a Ray head, a folder of another
            study or locked by another session, existing runs without resume.
        StudyFailed: some runs raised; the others were written.
        RunError: results could not be written (disk full, file-size limit, ...) or Ray
            could not start; the manifest lists the runs that were not written.
        KeyboardInterrupt: after writing finished runs and the manifest and stopping Ray;
            only whole files remain.
    """
    _check_options(backend, workers)
    address = (address or os.environ.get("RAY_ADDRESS") or None) if backend == "ray" else None
    if address:
        check_head(address)
    if backend == "serial" and run_fn is None:
        run_fn = default_run_fn()  # resolved here, sent to the child by reference
    # the child imports the engine while the folder is opened (prestarted by the CLI)
    child = serial.take(run_fn) if backend == "serial" else None
    try:
        root = _run_study(study, out_root, backend, workers, address, resume, extend, run_fn,
                          progress, child)
    finally:
        if child is not None:
            child.close()
    return root


def _run_study(study: Study, out_root: str | Path, backend: str, workers: int | None,
               address: str | None, resume: bool, extend: bool, run_fn: RunFn | None,
               progress: bool, child: serial.Child | None) -> Path:
    """:func:`run_study` after its options are checked (``child``: the serial backend's)."""
    store = results.open_store(study, out_root, resume=resume, extend=extend)
    store.acquire()
    try:
        pending, noted = _prepare(store, progress)
        if not pending:
            _nothing_to_do(store, noted, progress)
            return store.root
        info: dict[str, Any] = {}
        session = ray_session(workers, address, info) if backend == "ray" else \
            contextlib.nullcontext(1)
        with session as slots:
            try:
                store.begin(backend=backend, workers=workers, address=address,
                            runs_todo=len(pending), **info, **noted)
            except OSError as exc:
                raise RunError(f"cannot write results: {results.io_reason(exc)}") from None
            sink = _Sink(store, pending, Progress(len(pending), enabled=progress))
            _execute(pending, sink, backend, run_fn, slots, workers is not None and bool(address),
                     child)
    finally:
        store.release()
    if sink.failures:
        raise StudyFailed(sink.failures, len(study.specs))
    return store.root


def _nothing_to_do(store: results.Store, noted: dict[str, Any], progress: bool) -> None:
    """Every run is done: record checks, and an extended text even if it adds no run."""
    extended = store.extend_from is not None  # the manifest holds the new text (Store._extend)
    try:
        moved = store.ensure_params()
        if moved:
            noted = {**noted, "set_aside": noted.get("set_aside", []) + moved}
        if noted or extended or store.manifest.get("status") != "complete":
            store.manifest.update(status="complete", runs_done=len(store.done))
            store.manifest.setdefault("checks", []).append({"at": results.now(), **noted})
            store.write_manifest()
    except OSError as exc:
        raise RunError(f"cannot write results: {results.io_reason(exc)}") from None
    _say(progress, f"{store.root}: all {len(store.run_ids)} runs done; nothing to run"
                   + ("; the manifest now holds this study text" if extended else ""))


def _execute(pending: list[Item], sink: _Sink, backend: str, run_fn: RunFn | None,
             slots: int, strict: bool, child: serial.Child | None = None) -> None:
    """Run ``pending`` and record the session's end in the manifest, however it ends."""
    status, error = "interrupted", None
    try:
        if backend == "serial":
            assert child is not None, "run_study starts the serial child"
            _run_serial(pending, sink, child)
        else:
            if run_fn is None:  # compile once here; the workers then load numba's cache
                from tamerbench.engine.loop import warm_cache

                warm_cache(s for _, s in pending)
            groups = _groups(_costs(s for _, s in pending), slots, TASK_SECONDS)
            _run_ray([[pending[i] for i in g] for g in groups], sink, run_fn,
                     slots if strict else 2 * slots)
        sink.store.flush()
        status = "failed" if sink.failures else "complete"
    except results.WriteError as exc:
        status, error = "failed", exc.error
    except Exception:
        status = "failed"
        raise
    finally:
        _close(sink, status, error)


def _close(sink: _Sink, status: str, error: OSError | None) -> None:
    """Write what is buffered (if possible), then the session's end; one line on I/O faults."""
    sink.prog.close()
    if error is None:
        try:
            sink.store.flush()
        except results.WriteError as exc:
            status, error = "failed", exc.error
    unwritten = sink.store.buffered
    if error is not None:
        reason = f"not written: {results.io_reason(error)}"
        sink.failures += [{"run_id": r, "condition": sink.specs[r].condition, "error": reason}
                          for r in unwritten]
    try:
        sink.store.finish(status, sink.failures)
        recorded = "listed in the manifest's failures"
    except OSError as exc:
        recorded = f"the manifest could not be updated either ({results.io_reason(exc)})"
    if error is not None:
        raise RunError(f"cannot write results: {results.io_reason(error)}; {len(unwritten)} "
                       f"finished runs were not written ({recorded}); fix the cause and run "
                       "again with --resume") from None


def cli_run(args: Any) -> int:
    """``tamerbench run STUDY``: 0 when every run is done, 1 if some failed, 2 on bad input."""
    study = load_study(args.study)
    try:
        root = run_study(study, args.out, backend=args.backend, workers=args.workers,
                         address=args.address, resume=args.resume,
                         extend=getattr(args, "extend", False))
    except StudyFailed as exc:
        print(exc.failures[0]["error"], file=sys.stderr)
        print(f"tamerbench run: {exc}", file=sys.stderr)
        return 1
    except RunError as exc:
        print(f"tamerbench run: error: {exc}", file=sys.stderr)
        return 1
    print(f"results: {root} ({len(study.specs)} runs); report: tamerbench report {root}")
    return 0
