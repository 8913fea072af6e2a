"""User-facing errors.

Every mistake a user can make (a missing file, a broken mesh, an unknown hand, a malformed URDF or MJCF, NaNs in a
stage) raises :class:`InputError`. The CLI prints its one-line message and exits with code 2; it never shows a
traceback for these.
"""


class InputError(ValueError):
    """Bad user input. The message names the thing at fault and the reason, on one line."""

    def __init__(self, what: str, reason: str):
        self.what = str(what)
        self.reason = str(reason)
        super().__init__(f"{self.what}: {self.reason}")


def short_reason(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none), at most 160 characters: what a
    one-line error or warning quotes of a third-party failure."""
    text = str(exc).strip().splitlines()
    reason = text[0].strip() if text else ""
    reason = reason or type(exc).__name__
    return reason if len(reason) <= 160 else reason[:157] + "..."
