"""A reader of untrusted input in a box: ``python bounded_worker.py`` under ``RLIMIT_AS``.

Started once by the tests of bounded readers (``tests/test_bounded_inputs.py``), with its address
space capped; it imports coil once, then reads requests from stdin, one JSON line each:
``{"kind": ..., "arg": ..., "log": PATH}``. Each request runs in a forked child (so one child's
memory never counts against the next, and each gets a fresh 10 s budget): the child runs the
reader, its stdout and stderr going to ``log``, and exits 0 (read), 2 (refused in one line, as
``coil`` reports it) or 1 (anything else: a bug). The answer, one JSON line on stdout: the exit
status (``"timeout"`` when the child ran past the cap and was killed), the child's peak RSS in
KiB, its seconds, and the address-space limit the child ran under.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import time
import traceback

from coil.cli import build_parser, main
from coil.cli.failures import report_failure
from coil.config import RunConfig
from coil.config.files import read_config_file
from coil.demos.format import Demonstrations
from coil.demos.qpos import read_joint_file
from coil.io import read_json_object
from coil.robots.mjcf import load_body

CAP_S = 10.0


def _read(kind: str, arg: object) -> int:
    """Run one reader on ``arg``; the ``coil`` command's exit status convention."""
    if kind == "cli":
        return main(list(arg))  # type: ignore[arg-type]
    try:
        if kind == "config":
            RunConfig.from_dict(read_config_file(arg), where=str(arg))  # type: ignore[arg-type]
        elif kind == "body":
            load_body(arg)  # type: ignore[arg-type]
        elif kind == "manifest":
            read_json_object(arg, "manifest")  # type: ignore[arg-type]
        elif kind == "demos":
            Demonstrations.load(arg)  # type: ignore[arg-type]
        elif kind == "qpos":
            read_joint_file(arg)  # type: ignore[arg-type]
        else:
            raise AssertionError(f"unknown kind {kind!r}")
    except Exception as exc:
        return report_failure(f"read {kind}", exc, debug=False)
    return 0


def _child(request: dict) -> None:
    """The forked child: never returns."""
    status = 99
    try:
        fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        sys.stdout = sys.stderr = open(fd, "w", buffering=1, closefd=False)  # noqa: SIM115
        status = _read(request["kind"], request["arg"])
    except MemoryError:
        print("MemoryError (over the address-space cap)", file=sys.stderr)
        status = 3
    except BaseException:
        traceback.print_exc()
        status = 1
    finally:
        sys.stderr.flush()
        os._exit(status)


def serve() -> None:
    build_parser()  # every command's module imported before the first fork
    limit_as = resource.getrlimit(resource.RLIMIT_AS)[0]
    for line in sys.stdin:
        request = json.loads(line)
        start = time.monotonic()
        pid = os.fork()
        if pid == 0:
            _child(request)
        status: object = "timeout"
        while True:
            done, raw, usage = os.wait4(pid, os.WNOHANG)
            if done:
                status = os.waitstatus_to_exitcode(raw)
                break
            if time.monotonic() - start > CAP_S:
                os.kill(pid, signal.SIGKILL)
                _, raw, usage = os.wait4(pid, 0)
                break
            time.sleep(0.005)
        answer = {
            "status": status,
            "peak_rss_kib": usage.ru_maxrss,
            "seconds": round(time.monotonic() - start, 3),
            "limit_as": limit_as,
            "cap_s": CAP_S,
        }
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    serve()
