"""The exit codes of the ``tocopt`` command (shared by its subcommands)."""

import signal

__all__ = ["EXIT_OK", "EXIT_NOT_CONVERGED", "EXIT_USAGE", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "EXIT_HANGUP"]

EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 128 + signal.SIGINT   # 130, Ctrl-C
EXIT_TERMINATED = 128 + signal.SIGTERM   # 143, kill / a job scheduler's stop
EXIT_HANGUP = 128 + signal.SIGHUP        # 129, the terminal closed
