"""tests/support/forked.py, which the bad-input probes and the mutants' kill suites run in:
each run is `python ARGS` in a process of its own, so a crash, an exit code or a hang of one
is seen as a subprocess would show it, and leaves the server serving the next."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from forked import ForkServer


@pytest.fixture(scope="module")
def python():
    with ForkServer(preload=["json"]) as server:
        yield server


def _script(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_run_is_python_with_its_arguments_folder_and_environment(python, tmp_path):
    script = _script(tmp_path, "show.py",
                     "import os, sys\nprint(sys.argv[1:], os.getcwd(), os.environ['WHO'])\n"
                     "print('to stderr', file=sys.stderr)\nsys.exit(3)\n")
    done = python.run([script, "a", "b"], cwd=tmp_path, env={**os.environ, "WHO": "me"})
    assert done.returncode == 3
    assert done.stdout == f"['a', 'b'] {tmp_path} me\n"
    assert done.stderr == "to stderr\n"
    # -m runs a module as __main__, as python -m does; an uncaught exception is exit 1
    # with its traceback.
    module = python.run(["-m", "json.tool"], cwd=tmp_path)  # stdin is empty: an error
    assert module.returncode == 1 and "Expecting value" in module.stderr
    raised = python.run([_script(tmp_path, "raise.py", "raise KeyError('lost')\n")])
    assert raised.returncode == 1 and "KeyError: 'lost'" in raised.stderr


def test_a_crash_is_its_signal_and_the_server_serves_on(python, tmp_path):
    crash = _script(tmp_path, "crash.py", "import os, signal\nos.kill(os.getpid(), "
                    "signal.SIGSEGV)\n")
    assert python.run([crash]).returncode == -signal.SIGSEGV
    done = python.run([_script(tmp_path, "ok.py", "print('still here')\n")])
    assert (done.returncode, done.stdout) == (0, "still here\n")


def test_a_run_past_its_timeout_is_killed_and_raises(python, tmp_path):
    hang = _script(tmp_path, "hang.py", "import time\nprint('started', flush=True)\n"
                   "time.sleep(600)\n")
    start = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired) as stopped:
        python.run([hang], timeout=2)  # (a forked child prints in milliseconds)
    assert time.monotonic() - start < 300  # killed, not waited for
    assert stopped.value.output == "started\n"
    assert python.run([_script(tmp_path, "ok.py", "")]).returncode == 0  # served on
