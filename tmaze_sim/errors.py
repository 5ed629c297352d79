"""The user's mistakes, told apart from the code's.

A `UserError` is a mistake the user can fix: a bad option or value, a file or directory that is
missing, malformed or of another study, a task or configuration out of range. The command line
reports one in a single line with exit status 2 (tmaze_cli/main.py); any other exception is a
bug, reported as an internal error with exit status 1. It is a ValueError, so code that checks
values may still catch ValueError for both.
"""


class UserError(ValueError):
    """A mistake of the user's; the message names the cause and, where it can, the fix."""
