"""``python -m pipeline`` ends without the interpreter's teardown only when nothing needs it
(pipeline/__main__.py, ``_exit_now``): its output, its log and its exit status are kept."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

from pipeline.__main__ import _exit_now

_CHILD = r"""
import logging, sys
from pipeline.__main__ import _exit_now
log = logging.getLogger("fastexit")
log.addHandler(logging.FileHandler(sys.argv[1]))
log.setLevel(logging.INFO)
log.info("logged line")
sys.stdout.write("no newline at the end")
sys.stderr.write("err text")
_exit_now(3)
print("not reached")
"""


def test_fast_exit_keeps_output_log_and_status(tmp_path):
    logf = tmp_path / "x.log"
    env = {k: v for k, v in os.environ.items() if k != "ELASTOCAP_FAST_EXIT"}
    res = subprocess.run([sys.executable, "-c", _CHILD, str(logf)], capture_output=True, text=True, env=env)
    assert res.returncode == 3
    assert res.stdout == "no newline at the end" and res.stderr == "err text"
    assert logf.read_text() == "logged line\n"
    off = subprocess.run([sys.executable, "-c", _CHILD, str(logf)], capture_output=True, text=True,
                         env={**env, "ELASTOCAP_FAST_EXIT": "0"})
    assert off.returncode == 0 and off.stdout.endswith("not reached\n")  # the ordinary way: returns


def test_no_fast_exit_while_another_thread_runs(monkeypatch):
    monkeypatch.delenv("ELASTOCAP_FAST_EXIT", raising=False)
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        assert _exit_now(0) is None  # returned: the ordinary exit waits for (or ends) the thread
    finally:
        stop.set()
        t.join()
