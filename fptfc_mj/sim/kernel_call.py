"""Calls of compiled stage kernels through their addresses: the compiled driver's loop
(:mod:`fptfc_mj.sim.compiled`).

:func:`run_segment` is the loop of one segment of a pipeline, compiled once for every
pipeline: over steps k0 .. k1-1, each kernel in order,
``call_ref(at[i], k, refs[0], refs[i + 1])``, its status handled (RERUN at once, STOP after
the step). ``at[i]`` is the address of kernel i's *by-reference entry* — ``ref(k, bus_p,
view_p, bus_t, view_t)``, written by the compiled driver once per kernel, which reads the
bus and its view from the two pointers (:func:`from_ref`) and calls the kernel, inlined —
and ``refs`` holds the pointers to the bus and to each view in their native form, a buffer
per value once per chunk (the bus's written by :func:`pack`, each view's by the ``pack``
generated beside its kernel's entry, both with :func:`size_of` and :func:`store`). A
kernel call passes three words, not the hundreds of array fields of the bus and its view.

Nothing of a kernel is linked into the loop, and no Python object of a composition is
unboxed by it: a new pipeline composes without compiling anything but the kernels it has
not met (each compiled once per machine for the types it is called with, with a packer
for its views). The addresses are data, never constants in code, so every build stays valid in
the disk cache across processes.

The compiled driver (:func:`fptfc_mj.sim.compiled.address`) guarantees the match of
types: it compiles a kernel's entry for the numba types of the very objects it packs, and
checks that it returns a 64-bit integer (GO, RERUN or STOP). The arrays a packed value
holds are unowned in the copy (:func:`_unowned`): the driver keeps the objects alive while
the loop runs. An exception a kernel raises is propagated to the loop's caller as numba
propagates one between compiled functions.

This module imports numba; only the generated entries and the compiled driver import it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic

from fptfc_mj.stage import GO, STOP


@intrinsic
def from_ref(typingctx, pointer, typeref):
    """The value of type ``typeref`` at ``pointer`` (written by :func:`pack`), its arrays
    unowned (see :func:`_unowned`)."""
    ty = typeref.instance_type
    sig = ty(pointer, typeref)

    def codegen(context, builder, signature, args):
        slot = builder.bitcast(args[0], context.get_value_type(ty).as_pointer())
        value = _unowned(context, builder, ty, builder.load(slot))
        return impl_ret_borrowed(context, builder, ty, value)

    return sig, codegen


def _unowned(context, builder, ty, value):
    """``value`` with the meminfo of each array in it (through nested tuples) set to null.

    The segment's caller owns the arrays for the whole call, and a kernel keeps none of
    them: without an owner to count, the reference counting numba writes around the value
    compiles to nothing (it would otherwise count every array of the bus and the view on
    each call)."""
    if isinstance(ty, types.Array):
        array = context.make_array(ty)(context, builder, value=value)
        array.meminfo = cgutils.get_null_value(array.meminfo.type)
        return array._getvalue()
    if isinstance(ty, types.BaseTuple):
        for i, member in enumerate(ty.types):
            if isinstance(member, (types.Array, types.BaseTuple)):
                inner = _unowned(context, builder, member, builder.extract_value(value, i))
                value = builder.insert_value(value, inner, i)
        return value
    return value


def entry_types(bus_t, view_t) -> tuple:
    """The argument types of a kernel's by-reference entry."""
    return (types.int64, types.voidptr, types.voidptr, types.TypeRef(bus_t),
            types.TypeRef(view_t))


@intrinsic
def size_of(typingctx, value):
    """The bytes of ``value``'s native form."""
    sig = types.intp(value)

    def codegen(context, builder, signature, args):
        size = context.get_abi_sizeof(context.get_value_type(signature.args[0]))
        return context.get_constant(types.intp, size)

    return sig, codegen


@intrinsic
def store(typingctx, value, buffer):
    """``value``'s native form (its arrays unowned) written at ``buffer``'s data."""
    sig = types.none(value, buffer)

    def codegen(context, builder, signature, args):
        ty = signature.args[0]
        data = context.make_array(signature.args[1])(context, builder, args[1]).data
        slot = builder.bitcast(data, context.get_value_type(ty).as_pointer())
        builder.store(_unowned(context, builder, ty, args[0]), slot)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True)
def pack(bus):
    """A buffer holding ``bus`` (a :class:`fptfc_mj.stage.Bus`) in its native form, for
    :func:`from_ref` (the arrays in it stay valid while the objects they came from live).
    Each kernel's views are packed by its own generated ``pack``, so that this build's
    cache index holds the package's types only."""
    buffer = np.empty(size_of(bus), np.uint8)
    store(bus, buffer)
    return buffer


@intrinsic
def call_ref(typingctx, address, k, bus_p, view_p):
    """The kernel entry at ``address`` called on step ``k`` and the bus and view at the
    addresses ``bus_p`` and ``view_p``; its status."""
    sig = types.int64(address, k, bus_p, view_p)

    def codegen(context, builder, signature, args):
        argtys = (types.int64, types.voidptr, types.voidptr, types.voidptr, types.voidptr)
        fnty = context.call_conv.get_function_type(types.int64, argtys)
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        ptr = cgutils.voidptr_t
        null = ptr(None)
        status, res = context.call_conv.call_function(
            builder, callee, types.int64, argtys,
            [args[1], builder.inttoptr(args[2], ptr), builder.inttoptr(args[3], ptr), null,
             null])
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return res

    return sig, codegen


@njit(cache=True)
def run_segment(k0, k1, at, refs, stages):
    """Steps k0 .. k1-1 of a segment: its kernels (entries ``at``, views at ``refs[1:]``,
    the bus at ``refs[0]``) in order -> (status, the step to go on from, a stage index):
    (RERUN, k, the stage) at once; (STOP, k + 1, the last stage that stopped) after the
    step; (GO, k1, -1) at the end. Any other status comes back at once, as RERUN does (the
    driver refuses it, naming the stage)."""
    bus_p = refs[0]
    for k in range(k0, k1):
        stop = -1
        for i in range(at.size):
            s = call_ref(at[i], k, bus_p, refs[i + 1])
            if s != GO:
                if s != STOP:
                    return s, k, stages[i]
                stop = stages[i]
        if stop >= 0:
            return STOP, k + 1, stop
    return GO, k1, -1


__all__ = ["call_ref", "entry_types", "from_ref", "pack", "run_segment", "size_of", "store"]
