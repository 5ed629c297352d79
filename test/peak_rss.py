"""Run a command and write its own peak resident memory, in MB, to a file.

usage: python peak_rss.py REPORT COMMAND [ARG ...]

A process's peak resident memory (ru_maxrss) carries over its parent's: at exec the kernel
keeps the high-water mark of the memory it leaves, and a child made by fork or vfork leaves its
parent's. A child of the test process would so report the test process's hundreds of MB as its
own. This small process forks the command instead, so the command's peak starts at this one's
few MB, and wait4 gives that peak alone. The exit status is the command's; a signal that ends
the command ends this process too.
"""

import os
import signal
import sys

report, *command = sys.argv[1:]
pid = os.fork()
if pid == 0:
    try:
        os.execvp(command[0], command)
    finally:
        os._exit(127)
_, status, usage = os.wait4(pid, 0)
with open(report, "w") as out:
    out.write(f"{usage.ru_maxrss / 1024}\n")
if os.WIFSIGNALED(status):
    if os.WTERMSIG(status) != signal.SIGKILL:  # SIGKILL's action cannot be set, nor need be
        signal.signal(os.WTERMSIG(status), signal.SIG_DFL)
    os.kill(os.getpid(), os.WTERMSIG(status))
sys.exit(os.waitstatus_to_exitcode(status))
