"""Errors the user can act on. The CLI turns an `InputError` into one line and exit 2."""


class InputError(ValueError):
    """Bad user input: the message names the file, row or field that is wrong."""

