"""Ctrl-C is delivered again when it falls into a callback that C code called."""

from __future__ import annotations

import signal
import sys

import pytest

import fleetsync.mission.interrupt as interrupt


def test_an_interrupt_in_ordinary_code_raises_keyboard_interrupt():
    with pytest.raises(KeyboardInterrupt):
        interrupt.on_interrupt(signal.SIGINT, sys._getframe())


def test_an_interrupt_inside_an_llvmlite_callback_is_sent_again_not_raised(monkeypatch):
    # numba's object-cache notifier is such a callback: a KeyboardInterrupt raised in it is
    # printed as "Exception ignored" and lost, and the interrupted run went on to its end
    sent = []
    monkeypatch.setattr(interrupt.os, "kill", lambda pid, sig: sent.append((pid, sig)))
    monkeypatch.setattr(interrupt, "RETRY_S", 0.0)
    callback = {"__name__": "llvmlite.binding.executionengine"}
    exec(
        "def notify(handler):\n    handler(2, sys._getframe())\n",
        {"sys": sys, **callback},
        callback,
    )
    callback["notify"](interrupt.on_interrupt)  # does not raise
    for thread in list(interrupt.threading.enumerate()):
        if isinstance(thread, interrupt.threading.Timer):
            thread.join(1.0)
    assert sent == [(interrupt.os.getpid(), signal.SIGINT)]


def test_install_replaces_only_the_default_handler(monkeypatch):
    installed = {}
    monkeypatch.setattr(interrupt.signal, "signal", lambda sig, h: installed.update({sig: h}))
    monkeypatch.setattr(interrupt.signal, "getsignal", lambda sig: signal.default_int_handler)
    interrupt.install()
    assert installed == {signal.SIGINT: interrupt.on_interrupt}
    installed.clear()
    monkeypatch.setattr(interrupt.signal, "getsignal", lambda sig: signal.SIG_IGN)
    interrupt.install()  # a parent that ignores SIGINT (nohup, a test runner) keeps it so
    assert installed == {}


def test_a_retry_that_lands_while_the_command_exits_does_not_end_it_by_the_signal():
    # the first interrupt already ended the command (it prints "interrupted", exits 130); a
    # retry still pending then arrived at shutdown, with the default handler back, and the
    # process ended by SIGINT (status -2): CI saw it once in test_sigint_leaves_no_half...
    import subprocess

    code = (
        "import os, signal, sys\n"
        "from fleetsync.mission.interrupt import install, stop_listening\n"
        "install()\n"
        "stop_listening()\n"  # what the CLI does once it exits with 130
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "sys.exit(130)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert done.returncode == 130, done.stderr[-300:]


def _import_failed_by_interrupt() -> ImportError:
    # what pybind11 raises when Ctrl-C lands while a module (matplotlib's) initialises
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as pressed:
            raise ImportError("initialization failed") from pressed
    except ImportError as failed:
        return failed


def test_an_error_raised_from_an_interrupt_is_the_interrupt():
    assert interrupt.caused_by_interrupt(_import_failed_by_interrupt())
    assert interrupt.caused_by_interrupt(KeyboardInterrupt())
    assert not interrupt.caused_by_interrupt(ImportError("initialization failed"))
    looped = ValueError("a")
    looped.__context__ = ValueError("b")
    looped.__context__.__context__ = looped  # a cycle in the chain still ends
    assert not interrupt.caused_by_interrupt(looped)


def test_the_command_reports_an_interrupted_import_as_interrupted_not_as_a_bug(monkeypatch, capsys):
    # CI saw "internal error: ImportError: initialization failed ... This is a bug" and exit 1
    # from test_sigint_leaves_no_half_written_file: the key landed in matplotlib's import
    from fleetsync.mission import cli

    def command(standalone_mode: bool) -> int:
        raise _import_failed_by_interrupt()

    monkeypatch.setattr(cli, "app", command)
    monkeypatch.setattr(interrupt, "stop_listening", lambda: None)
    with pytest.raises(SystemExit) as ended:
        cli._main()
    assert ended.value.code == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "bug" not in err
