import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from snakeshape.signals import Terminated, exit_code, terminate_as_interrupt

CHILD = textwrap.dedent(
    """
    import os, signal, sys, time
    from snakeshape.signals import terminate_as_interrupt, exit_code
    try:
        with terminate_as_interrupt():
            try:
                print("ready", flush=True)  # only once the handler and the cleanup are set
                time.sleep(30)
            finally:
                os.kill(os.getpid(), signal.SIGTERM)  # a second one while cleaning up
                print("cleanup done", flush=True)
    except KeyboardInterrupt as exc:
        print(f"interrupt {type(exc).__name__}: {exc}", flush=True)
        print("handler restored", signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, flush=True)
        sys.exit(exit_code(exc))
    print("not interrupted", flush=True)
    """
)


def test_sigterm_becomes_keyboard_interrupt():
    p = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "ready"
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 143
    assert out.splitlines() == [
        "cleanup done",
        "interrupt Terminated: terminated by SIGTERM",
        "handler restored True",
    ]


def test_handler_restored_and_exit_codes():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt) as info, terminate_as_interrupt():
        assert signal.getsignal(signal.SIGTERM) is not before
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises as soon as the signal is delivered
    assert isinstance(info.value, Terminated)
    assert signal.getsignal(signal.SIGTERM) is before
    assert exit_code(info.value) == 143
    assert exit_code(KeyboardInterrupt()) == 130
