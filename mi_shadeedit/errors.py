"""The one exception type the package raises for bad input."""


class ShadeEditError(ValueError):
    """A user-facing error: its message is one line that says what is wrong and how to fix it."""


def checked_calls(cls):
    """Class decorator: calling the constructor or a public method with arguments it does
    not take (an unknown keyword, one missing, too many) raises a :class:`ShadeEditError`
    that names them, not a bare ``TypeError``. Put it above ``@dataclass``."""
    import functools
    import inspect

    def checked(f, what):
        signature = inspect.signature(f)

        @functools.wraps(f)
        def call(*args, **kwargs):
            try:
                signature.bind(*args, **kwargs)
            except TypeError as e:
                raise ShadeEditError(f"{what}: {e}") from None
            return f(*args, **kwargs)

        return call

    for name, f in list(vars(cls).items()):
        if inspect.isfunction(f) and (name == "__init__" or not name.startswith("_")):
            what = cls.__name__ if name == "__init__" else f"{cls.__name__}.{name}"
            setattr(cls, name, checked(f, what))
    return cls
