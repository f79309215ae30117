"""The one exception type the package raises for bad input."""


class ShadeEditError(ValueError):
    """A user-facing error: its message is one line that says what is wrong and how to fix it."""
