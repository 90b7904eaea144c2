"""The one error type a user can cause.

Library code raises :class:`GraspcycleError` with a one-line message for anything that comes from
the user's input (a config key, a file, a flag). The CLI prints the message without a traceback and
exits with code 2; everything else is a bug and keeps its traceback.
"""


class GraspcycleError(Exception):
    """A problem with the user's input, described in one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))
