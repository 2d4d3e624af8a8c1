"""Errors and warnings that users see.

Every message names the thing that is wrong (a file, an argument, an index), what was found and
what was expected, and how to fix it, in one line. The CLI prints ``ShgridError`` as one line on
stderr with exit code 2 (bad input) and ``ShgridWarning`` as one ``warning:`` line.
"""


class ShgridError(Exception):
    """Bad input or an unusable environment; the message is one line meant for the user."""


class ShgridWarning(UserWarning):
    """Something suspicious in the input that does not stop the job (negative radiance, ...)."""


class OutOfSpaceError(ShgridError):
    """An output that could not be written for want of room: a full disk, a quota, a file-size limit.

    One line: ``{path}: {what}: {needed}; {remedy}, then {then}``. ``path`` is the file being
    written (its final name), ``needed`` says the bytes it needed and the room there was (the free
    space, or the limit); ``remedy`` is what to do about it ("free space on ..."), ``then`` how to
    go on: "run the command again" by default, "run the same command with --resume" for a bake
    whose finished bricks are kept (:meth:`with_then`).
    """

    def __init__(self, path: str, what: str, needed: str, remedy: str, then: str = "run the command again"):
        self.path, self.what, self.needed, self.remedy, self.then = path, what, needed, remedy, then
        super().__init__(f"{path}: {what}: {needed}; {remedy}, then {then}")

    def with_then(self, then: str) -> "OutOfSpaceError":
        """The same error with another way to go on once there is room."""
        return OutOfSpaceError(self.path, self.what, self.needed, self.remedy, then)
