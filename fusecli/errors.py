"""User-facing errors of fuse and the exit codes they map to.

Every mistake a user can make (bad file, bad YAML, unknown model) raises a ``FuseError``
subclass whose message says what went wrong, where (file:line or config key) and how to fix it.
The CLI prints the message on one line and exits with ``exit_code``. Anything else escaping to
the CLI is an internal error (exit 1) and a bug.
"""

from __future__ import annotations


class FuseError(Exception):
    """Base class of all errors caused by input the user controls."""

    exit_code: int = 2
    kind: str = "error"

    def __init__(self, message: str, *, where: str | None = None, hint: str | None = None):
        self.message = message
        self.where = where
        self.hint = hint
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """Return ``where: message (hint)`` on a single line (control characters escaped)."""
        text = self.message if not self.where else f"{self.where}: {self.message}"
        if self.hint:
            text = f"{text} — {self.hint}"
        text = " ".join(printable(text, MAX_MESSAGE).split())
        return text


#: longest message printed (a message quoting a binary file must never flood the terminal)
MAX_MESSAGE = 2000


def printable(text: str, limit: int = 80) -> str:
    """``text`` with control and undecodable characters escaped, cut to ``limit`` characters."""
    out = []
    n = 0
    for ch in text:
        if ch in "\n\t " or (ch.isprintable() and ch != "\ufffd"):
            piece = ch
        else:
            piece = ascii(ch)[1:-1] if ch != "\ufffd" else "?"
        n += len(piece)
        if n > limit:
            out.append("…")
            break
        out.append(piece)
    return "".join(out)


class InputError(FuseError):
    """A log file that cannot be read: missing, empty, malformed, wrong units or columns."""

    kind = "input error"


class ConfigError(FuseError):
    """A YAML config or mapping that is invalid: unknown key, bad value, wrong type."""

    kind = "config error"


class OutputError(FuseError):
    """An output that cannot or must not be written: unwritable path, disk full, an input."""

    kind = "output error"


class ModelError(FuseError):
    """An unknown model, parameter or unsupported model/filter combination."""

    kind = "model error"


class NumericalError(FuseError):
    """Estimation failed numerically (non-finite state, covariance not positive definite)."""

    kind = "numerical error"
    exit_code = 3


#: termination signals received (SIGTERM/SIGHUP numbers, appended by the CLI's handler). The
#: handler also raises, but an exception raised while Python runs a finaliser (``__del__``, a
#: weakref callback) is printed and dropped: outputs check this list before they are committed
TERMINATION_SIGNALS: list[int] = []


def check_not_terminated() -> None:
    """Raise KeyboardInterrupt when a termination signal arrived (an output must not be
    committed after it, even if the exception the handler raised was swallowed)."""
    if TERMINATION_SIGNALS:
        raise KeyboardInterrupt(TERMINATION_SIGNALS[-1])
