"""Starting a CLI subprocess as a user's terminal would, for the tests that interrupt it."""
from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn``: SIGINT back to its default in the child. A test run started in the background
    (``cmd &``, nohup, some CI runners) inherits SIGINT *ignored*, and a Python started with it
    ignored never raises KeyboardInterrupt, so a Ctrl-C test would test nothing of ours."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
