"""`python ARGS` for many short runs, each in a process of its own, without paying Python's
start-up each time: a server process imports what the runs need once, then forks a child
for each run, which executes ARGS (a script and its arguments, or -m and a module) as
`python` would, with its own environment, folder, stdout and stderr. A crash or a hang of
one run is that run's alone: its signal comes back as a negative return code, as from
subprocess.run, and a run past its timeout is killed and raises subprocess.TimeoutExpired.

    with ForkServer(preload=["fmpy"]) as python:
        done = python.run(["tests/support/fmu_probe.py", fmu, "nan_rpm"], timeout=60)

What Python reads only as it starts (LD_PRELOAD, PYTHONPATH, the sanitizers' options) is
the server's: it is started with this process's environment. Linux only (fork,
pidfd). The server is single-threaded, so a fork holds no lock another thread took.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path


class ForkServer:
    def __init__(self, preload: Sequence[str] = (), path: Sequence[Path | str] = ()):
        """preload: modules the server imports before its first fork, or "module:function"
        to call one too (to fill a cache each run would fill); path: folders put first on
        its sys.path, for them."""
        self._process = subprocess.Popen(
            [sys.executable, __file__, json.dumps([str(p) for p in path]), *preload],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        ready = self._process.stdout.readline()
        if ready != "ready\n":
            self.close()
            raise RuntimeError(f"the fork server did not start (it said {ready!r})")

    def run(self, args: Sequence[str | Path], *, env: dict[str, str] | None = None,
            cwd: Path | str | None = None, timeout: float | None = None
            ) -> subprocess.CompletedProcess:
        """`python *args` in a forked child: its return code, stdout and stderr (text)."""
        args = [str(a) for a in args]
        request = {"args": args, "env": dict(os.environ if env is None else env),
                   "cwd": str(cwd or os.getcwd()), "timeout": timeout}
        self._process.stdin.write(json.dumps(request) + "\n")
        self._process.stdin.flush()
        line = self._process.stdout.readline()
        if not line:
            raise RuntimeError(f"the fork server died (exit {self._process.wait()})")
        reply = json.loads(line)
        if reply["timed_out"]:
            raise subprocess.TimeoutExpired([sys.executable, *args], timeout,
                                            reply["stdout"], reply["stderr"])
        return subprocess.CompletedProcess([sys.executable, *args], reply["returncode"],
                                           reply["stdout"], reply["stderr"])

    def close(self) -> None:
        if self._process.poll() is None:
            self._process.stdin.close()  # the server ends at the end of its input
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._process.stdout.close()

    def __enter__(self) -> ForkServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- the server ------------------------------------------------------------------------


def _serve(path: list[str], preload: list[str]) -> None:
    import importlib

    sys.path[:0] = path
    for name in preload:
        module, _, function = name.partition(":")
        loaded = importlib.import_module(module)
        if function:
            getattr(loaded, function)()
    requests, replies = sys.stdin, sys.stdout
    replies.write("ready\n")
    replies.flush()
    for line in requests:
        replies.write(json.dumps(_one_run(json.loads(line))) + "\n")
        replies.flush()


def _one_run(request: dict) -> dict:
    import select
    import signal

    with tempfile.TemporaryDirectory(prefix="forked-") as folder:
        out_path, err_path = Path(folder) / "stdout", Path(folder) / "stderr"
        pid = os.fork()
        if pid == 0:
            _child(request, out_path, err_path)  # never returns
        timed_out = False
        with open(os.pidfd_open(pid), closefd=True) as pidfd:
            if not select.select([pidfd], [], [], request["timeout"])[0]:
                os.kill(pid, signal.SIGKILL)
                timed_out = True
        _, status = os.waitpid(pid, 0)
        return {"returncode": os.waitstatus_to_exitcode(status), "timed_out": timed_out,
                "stdout": out_path.read_text(errors="replace"),
                "stderr": err_path.read_text(errors="replace")}


def _child(request: dict, out_path: Path, err_path: Path) -> None:
    """Becomes `python *args`: exits with its code, never returns."""
    import runpy
    import traceback

    code = 1
    try:
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)  # not the server's requests
        os.dup2(os.open(out_path, os.O_WRONLY | os.O_CREAT, 0o600), 1)
        os.dup2(os.open(err_path, os.O_WRONLY | os.O_CREAT, 0o600), 2)
        sys.stdin = open(0, closefd=False)
        sys.stdout = open(1, "w", closefd=False)
        sys.stderr = open(2, "w", closefd=False)
        os.environ.clear()
        os.environ.update(request["env"])
        os.chdir(request["cwd"])
        args = request["args"]
        try:
            if args[0] == "-m":
                sys.argv = [args[1], *args[2:]]
                sys.path.insert(0, request["cwd"])
                runpy.run_module(args[1], run_name="__main__", alter_sys=True)
            else:
                sys.argv = list(args)
                sys.path.insert(0, str(Path(args[0]).resolve().parent))
                runpy.run_path(args[0], run_name="__main__")
            code = 0
        except SystemExit as stop:
            code = _exit_code(stop.code)
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


def _exit_code(code) -> int:
    """What Python's exit status is for sys.exit(code)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


if __name__ == "__main__":
    _serve(json.loads(sys.argv[1]), sys.argv[2:])
