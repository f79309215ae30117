"""The one exception type the package raises for bad input."""


class ShadeEditError(ValueError):
    """A user-facing error: its message is one line that says what is wrong and how to fix it."""


class MissingExtra(ShadeEditError):
    """An optional dependency (one of the package's pip extras) is not installed; the
    message names the extra to install."""


class MissingExtraAttribute(MissingExtra, AttributeError):
    """:class:`MissingExtra` for a package attribute (``mi_shadeedit.Editor``): an
    AttributeError too, so that ``hasattr`` says False instead of raising."""


#: Set by :func:`sigint_handler`. Mitsuba runs Python plugins from C++ while it loads a
#: scene, and a KeyboardInterrupt raised in one came back as a load error naming it, or not
#: at all (a Ctrl-C lost: the command ran to its end); long work checks this as well.
_interrupted = False


def sigint_handler(signum, frame):
    """The ``shadeedit`` command's SIGINT handler: Python's own, and a note that it ran."""
    global _interrupted
    _interrupted = True
    raise KeyboardInterrupt


def check_interrupted() -> None:
    """Raise KeyboardInterrupt if :func:`sigint_handler` ran (whatever swallowed it)."""
    if _interrupted:
        raise KeyboardInterrupt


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
