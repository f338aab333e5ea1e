"""Errors that the command line turns into exit codes."""


class UserError(Exception):
    """Bad input (a study file, a key, a value, a path): one-line message, exit code 2."""
