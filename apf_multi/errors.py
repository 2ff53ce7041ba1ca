"""Error classes shared by every part of the package (no dependencies).

Each is a user-facing problem: the command line prints its message and exits with status 2.
"""


class UsageError(Exception):
    """Bad input from the user: a file, an argument or a parameter that cannot be used."""


class BagError(UsageError):
    """A bag that is missing, is not a bag, or lacks what the analysis needs."""
