"""Argument types of the ``traction`` commands: a refused value names what was expected.

argparse turns the :class:`argparse.ArgumentTypeError` into ``error: argument --NAME: ...``
and exit status 2, before any work starts.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable, TypeVar

T = TypeVar("T")


def _parse(text: str, kind: Callable[[str], T], what: str) -> T:
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a {what}") from None


def _number(text: str) -> float:
    return _parse(text, float, "number")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def _whole(text: str) -> int:
    return _parse(text, int, "whole number")


def positive_int(text: str) -> int:
    """A whole number >= 1."""
    value = _whole(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number >= 1")
    return value


def int_between(low: int, high: int) -> Callable[[str], int]:
    """An argument type: a whole number in [low, high]."""
    def parse(text: str) -> int:
        value = _whole(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text!r} must be a whole number in "
                                             f"[{low}, {high}]")
        return value
    return parse
