"""A call with its warnings not shown: a capture read for its numbers, whose InputWarnings a test does not check."""

import warnings


def quietly(function, *args, **kwargs):
    """function(*args, **kwargs) with its warnings not shown."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return function(*args, **kwargs)
