"""SIGTERM and Ctrl-C as exceptions that wait for a log record to be whole.

The process entry point (`uuv_hil.cli.main`) owns one `SignalGuard`: it installs the
handlers for the command's run and hands the guard to the Recorders the command opens.
The mcap writer is pure Python: interrupted halfway, it would leave a torn record in the
chunk. Inside `with guard:` (per thread, nestable) the handlers queue their exception,
raised when the outermost block ends.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


class SignalGuard(threading.local):
    """Holds back the exception of a SIGTERM/Ctrl-C until the block being written ends."""

    depth = 0
    pending: BaseException | None = None

    def __enter__(self) -> None:
        self.depth += 1

    def __exit__(self, *exc: object) -> None:
        self.depth -= 1
        if not self.depth and self.pending is not None:
            pending, self.pending = self.pending, None
            raise pending

    @contextmanager
    def raise_on_sigterm(self) -> Iterator[SignalGuard]:
        """Inside the block, SIGTERM raises SystemExit(143) so `finally` and `with` clean up.

        Ctrl-C still raises KeyboardInterrupt. Both wait for a guarded write in progress to
        finish, so a log is never torn. A signal that lands while compiled code (a numba
        kernel boxing its result) is calling back into Python comes back from it as a
        SystemError caused by that exception (or by a SystemError that is): leaving the
        block, it is the signal's again.
        Only the main thread can install signal handlers; elsewhere this does nothing.
        """
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def _raise(signum: int, _frame: object) -> None:
            exc = KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum)
            if self.depth:
                self.pending = exc
                return
            raise exc

        previous = {sig: signal.signal(sig, _raise) for sig in (signal.SIGTERM, signal.SIGINT)}
        try:
            yield self
        except SystemError as exc:
            signalled = _signal_under(exc)
            if signalled is None:
                raise
            raise signalled from None
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def _signal_under(exc: SystemError) -> KeyboardInterrupt | SystemExit | None:
    """The signal's exception at the root of a chain of SystemErrors, or None."""
    cause = exc.__cause__
    while isinstance(cause, SystemError):
        cause = cause.__cause__
    return cause if isinstance(cause, KeyboardInterrupt | SystemExit) else None
