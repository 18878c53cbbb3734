"""Child processes must not outlive the server that started them.

A process spawned by the server (a job worker, the upload-check process) gets the server's pid;
a daemon thread exits the process at once when its parent changes (the server was killed with
SIGKILL, or the test process that owned it ended without stopping it). This works whatever the
child is doing, including waiting on a lock or a pipe the dead parent left behind.
"""

from __future__ import annotations

import os
import threading
import time


def exit_with_parent(parent_pid: int, every_s: float = 1.0) -> None:
    """Start the watchdog thread (call first thing in the child)."""

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(0)
            time.sleep(every_s)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
