"""The failures the commands raise that are not those of a module below them (cli.py maps every failure to its
exit status), and the handling of a second Ctrl-C while the first is reported."""

from __future__ import annotations

import signal


class CommandError(Exception):
    """A user-facing failure of the command's arguments: printed as 'primctl: <message>', exit status 2."""


class InputError(Exception):
    """An input file that is well formed but does not hold what the command needs (reports without the tree's
    nodes, labels of none of the reports' recordings): 'primctl: <message>', exit status 3."""


class Interrupted(Exception):
    """Ctrl-C ended a command; the message says what was saved. Exit status 130."""


class LiveError(Exception):
    """The LCM bus cannot be used (a URL LCM refuses, a server that does not answer). Exit status 6."""


_handler_before_interrupt = None  # SIGINT's handler while a Ctrl-C is being reported (None: not ignoring)


def ignore_further_interrupts() -> None:
    """A second Ctrl-C while the first is being reported would end in a traceback (it lands in whatever the
    report runs): the user has said it, once is enough. cli.main() restores the handler when it returns."""
    global _handler_before_interrupt
    if _handler_before_interrupt is None:
        _handler_before_interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)


def restore_interrupts() -> None:
    global _handler_before_interrupt
    if _handler_before_interrupt is not None:
        signal.signal(signal.SIGINT, _handler_before_interrupt)
        _handler_before_interrupt = None
