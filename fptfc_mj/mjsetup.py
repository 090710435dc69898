"""MuJoCo set-up shared by every layer: the warning handler is taken over so that no
MUJOCO_LOG.TXT lands in the working directory; warnings are collected here and the plants
turn them into divergence. The library the bindings loaded (:func:`library`), and its
profiling timers switched off while a simulation steps (:func:`untimed`)."""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco

_messages: list[str] = []


def _handler(message: str) -> None:
    _messages.append(str(message).strip())


def install() -> None:
    """Route MuJoCo warnings to this module (idempotent)."""
    mujoco.set_mju_user_warning(_handler)


def pending() -> bool:
    """Whether a warning arrived since the last :func:`pop` (cheap: the step loop asks
    every step)."""
    return bool(_messages)


def pop() -> list[str]:
    """Warnings seen since the last call."""
    out = list(_messages)
    _messages.clear()
    return out


install()


@functools.cache
def library() -> ctypes.CDLL | None:
    """The libmujoco the bindings loaded (ctypes), or None where it is not found by name
    next to them."""
    folder = Path(mujoco.__file__).parent
    names = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not names:
        return None
    try:
        return ctypes.CDLL(str(names[0]))
    except OSError:
        return None


@functools.cache
def _timer_slot() -> ctypes.c_void_p | None:
    lib = library()
    try:
        return None if lib is None else ctypes.c_void_p.in_dll(lib, "mjcb_time")
    except ValueError:
        return None


class untimed:
    """Within: MuJoCo's profiling timers are off, its ``mjcb_time`` callback cleared, then
    put back. The bindings install a clock there by default, which every stage of a physics
    step calls twice to fill ``mjData.timer``; nothing here reads those timers, and the
    clock took 12-13% of the paper model's ``mj_step`` (7.9 against 6.8 us, measured). The
    simulation is the same: the timers only record. A class, not a generator: the core
    enters it once per call of its stepping (an env's step among them)."""

    __slots__ = ("_saved",)

    def __enter__(self) -> None:
        slot = _timer_slot()
        self._saved = None if slot is None else slot.value
        if self._saved is not None:
            slot.value = None

    def __exit__(self, *exc) -> None:
        if self._saved is not None:
            _timer_slot().value = self._saved
