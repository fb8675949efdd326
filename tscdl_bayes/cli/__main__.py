import signal
import sys

if hasattr(signal, "pthread_sigmask"):  # a Ctrl-C during the imports waits for main() (cli._hold_ctrl_c)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})

from tscdl_bayes.cli import run  # noqa: E402

run()
