"""MuJoCo's contact filter for this process: MuJoCo's own rule, plus an exact test that drops
cylinder-box pairs which cannot touch before MuJoCo's convex narrowphase runs on them.

Contract: `install()` sets MuJoCo's `mjcb_contactfilter` (global to the process, as all of
MuJoCo's callbacks are) to a compiled C function that rejects a candidate geom pair
- exactly when MuJoCo's built-in filter would (the contype/conaffinity bitmask, which an
  installed filter replaces), or
- when the pair is a cylinder and a box, in either order, and no point of the cylinder lies
  inside the box grown by the pair's margin (MuJoCo's: the larger geom margin, or the override
  margin) plus 1 um.
  The test clips the cylinder's axis to each of the box's three slabs, each widened by how far
  the cylinder's disc reaches across it, and rejects when nothing of the axis is left.
So it rejects only pairs in which MuJoCo's narrowphase finds no contact: contacts, and so
episodes, are the same with and without it, bit for bit (tests/test_mujoco_contact_filter.py).
Why it pays: a peg in a hole of small clearance overlaps the bounding boxes of most of the
ring's segments, and MuJoCo ran its convex test (GJK) on each of them, every step.

A filter installed before by someone else is kept (`install` returns False), and where the
byte offsets below cannot be found nothing is installed: MuJoCo's own filter applies.

The filter reads the model's and the data's fields at their byte offsets in this MuJoCo's
structs. `install` finds them once per process, by value in a probe model, and hands them to
the compiled code through the symbol `LAYOUT_SYMBOL`, never as constants of its code: so numba
caches the filter on disk, and a process with another MuJoCo build uses its own offsets.
"""

from __future__ import annotations

import ctypes
import functools

import llvmlite.binding
import mujoco
import numpy as np
from llvmlite import ir
from numba import cfunc, types
from numba.core.ccallback import CFunc
from numba.extending import intrinsic

TOLERANCE = 1e-6  # m: a pair is rejected only when this much farther apart than its margin
LAYOUT_SYMBOL = "btmg_mujoco_contact_filter_layout"
# LAYOUT's entries: byte offsets of mjModel / mjData fields, then MuJoCo constants
(
    GEOM_TYPE, GEOM_CONTYPE, GEOM_CONAFFINITY, GEOM_SIZE, GEOM_MARGIN, ENABLE_FLAGS, OVERRIDE_MARGIN,
    GEOM_XPOS, GEOM_XMAT, CYLINDER, BOX, OVERRIDE_BIT, LAYOUT_SIZE,
) = range(13)  # fmt: skip
LAYOUT = np.zeros(LAYOUT_SIZE, dtype=np.int64)  # lives as long as the process: the symbol points here

_PROBE = """<mujoco><worldbody><geom type="box" size="1 1 1"/>
<body><freejoint/><geom type="cylinder" size="0.1 0.2"/></body></worldbody></mujoco>"""


def _offset_of(struct_address: int, value: int | float, kind: type, limit: int = 1 << 21) -> int:
    """Byte offset of the first `kind` slot holding `value` in the struct at `struct_address`,
    read from its start in chunks, so nothing past the field found is read."""
    size, chunk = ctypes.sizeof(kind), 512
    for start in range(0, limit // size, chunk):
        pointer = ctypes.cast(struct_address + start * size, ctypes.POINTER(kind))
        hits = np.flatnonzero(np.ctypeslib.as_array(pointer, shape=(chunk,)) == value)
        if hits.size:
            return (start + int(hits[0])) * size
    raise LookupError(f"no field holding {value!r} in the first {limit} bytes")


def _find_layout() -> None:
    """Fill LAYOUT from a probe model: pointer fields by their arrays' addresses, option fields
    by sentinel values written into the probe for the search (MuJoCo reads neither meanwhile)."""
    model = mujoco.MjModel.from_xml_string(_PROBE)
    data = mujoco.MjData(model)
    for index, name in ((GEOM_TYPE, "geom_type"), (GEOM_CONTYPE, "geom_contype"),
                        (GEOM_CONAFFINITY, "geom_conaffinity"), (GEOM_SIZE, "geom_size"),
                        (GEOM_MARGIN, "geom_margin")):  # fmt: skip
        LAYOUT[index] = _offset_of(model._address, getattr(model, name).ctypes.data, ctypes.c_int64)
    for index, name in ((GEOM_XPOS, "geom_xpos"), (GEOM_XMAT, "geom_xmat")):
        LAYOUT[index] = _offset_of(data._address, getattr(data, name).ctypes.data, ctypes.c_int64)
    model.opt.enableflags = 0x5EC7E1
    LAYOUT[ENABLE_FLAGS] = _offset_of(model._address, 0x5EC7E1, ctypes.c_int32)
    model.opt.o_margin = 0.123456789012345
    LAYOUT[OVERRIDE_MARGIN] = _offset_of(model._address, 0.123456789012345, ctypes.c_double)
    LAYOUT[CYLINDER] = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
    LAYOUT[BOX] = int(mujoco.mjtGeom.mjGEOM_BOX)
    LAYOUT[OVERRIDE_BIT] = int(mujoco.mjtEnableBit.mjENBL_OVERRIDE)


@intrinsic
def _layout(typing_context, index):
    """LAYOUT[index], read through the symbol (resolved when the compiled code is loaded)."""

    def generate(context, builder, signature, values):
        try:
            table = builder.module.get_global(LAYOUT_SYMBOL)
        except KeyError:
            table = ir.GlobalVariable(builder.module, ir.IntType(64), LAYOUT_SYMBOL)
            table.linkage = "external"
        return builder.load(builder.gep(table, [values[0]]))

    return types.int64(index), generate


def _load_at(value_type: types.Type):
    """Code that loads a `value_type` from struct + offset bytes (the arguments' first two values)."""

    def generate(context, builder, signature, values):
        address = builder.add(builder.ptrtoint(values[0], ir.IntType(64)), values[1])
        return builder.load(builder.inttoptr(address, context.get_value_type(value_type).as_pointer()))

    return generate


@intrinsic
def _field(typing_context, struct, offset, kind):
    """The `kind` (a numba number type, e.g. types.int32) at struct + offset bytes."""
    return kind.instance_type(struct, offset, kind), _load_at(kind.instance_type)


@intrinsic
def _array(typing_context, struct, offset, kind):
    """The array of `kind` that the pointer field at struct + offset bytes points to."""
    pointer = types.CPointer(kind.instance_type)
    return pointer(struct, offset, kind), _load_at(pointer)


def _contact_filter(model, data, geom1, geom2):
    contype = _array(model, _layout(GEOM_CONTYPE), types.int32)
    conaffinity = _array(model, _layout(GEOM_CONAFFINITY), types.int32)
    if (contype[geom1] & conaffinity[geom2]) == 0 and (contype[geom2] & conaffinity[geom1]) == 0:
        return 1
    kind = _array(model, _layout(GEOM_TYPE), types.int32)
    # either order: MuJoCo's midphase passes the pair in geom order, not by type (a box before a
    # cylinder whose geom comes later: the dual-arm scene's free peg against the ring)
    if kind[geom1] == _layout(CYLINDER) and kind[geom2] == _layout(BOX):
        cylinder_geom, box_geom = geom1, geom2
    elif kind[geom1] == _layout(BOX) and kind[geom2] == _layout(CYLINDER):
        cylinder_geom, box_geom = geom2, geom1
    else:
        return 0
    size = _array(model, _layout(GEOM_SIZE), types.float64)
    if _field(model, _layout(ENABLE_FLAGS), types.int32) & _layout(OVERRIDE_BIT):
        margin = _field(model, _layout(OVERRIDE_MARGIN), types.float64)
    else:
        geom_margin = _array(model, _layout(GEOM_MARGIN), types.float64)
        margin = max(geom_margin[geom1], geom_margin[geom2])
    xpos = _array(data, _layout(GEOM_XPOS), types.float64)
    xmat = _array(data, _layout(GEOM_XMAT), types.float64)
    radius, half_length = size[3 * cylinder_geom], size[3 * cylinder_geom + 1]
    cylinder, box = 3 * cylinder_geom, 3 * box_geom
    cylinder_rotation, box_rotation = 9 * cylinder_geom, 9 * box_geom
    # the cylinder's points are centre + t axis + a disc of the radius, t in [-half_length, half_length]
    lowest, highest = -half_length, half_length
    for k in range(3):  # the box's axes: column k of its rotation (row-major)
        along = 0.0  # the centres' offset along axis k
        tilt = 0.0  # the cylinder axis' component along it
        for row in range(3):
            axis = xmat[box_rotation + 3 * row + k]
            along += (xpos[cylinder + row] - xpos[box + row]) * axis
            tilt += xmat[cylinder_rotation + 3 * row + 2] * axis
        reach = size[box + k] + margin + TOLERANCE + radius * np.sqrt(max(0.0, 1.0 - tilt * tilt))
        if abs(tilt) < 1e-12:  # the axis runs across this slab: inside it everywhere or nowhere
            if abs(along) > reach:
                return 1
            continue
        first, last = (-reach - along) / tilt, (reach - along) / tilt
        lowest = max(lowest, min(first, last))
        highest = min(highest, max(first, last))
        if lowest > highest:
            return 1
    return 0


@functools.cache
def compiled_filter() -> CFunc | None:
    """The filter, compiled or loaded from numba's cache at the first call; None where this
    MuJoCo's fields cannot be found."""
    try:
        _find_layout()
    except (LookupError, AttributeError):  # a field not found, or a MuJoCo that renamed one
        return None
    llvmlite.binding.add_symbol(LAYOUT_SYMBOL, LAYOUT.ctypes.data)
    signature = types.intc(types.voidptr, types.voidptr, types.intc, types.intc)
    return cfunc(signature, cache=True, error_model="numpy")(_contact_filter)


def install() -> bool:
    """Make the filter MuJoCo's contact filter for this process; False if another filter is
    installed or this MuJoCo's fields were not found (MuJoCo's own filter then applies)."""
    compiled = compiled_filter()
    if compiled is None:
        return False
    current = mujoco.get_mjcb_contactfilter()
    if current is compiled.ctypes:
        return True
    if current is not None:
        return False
    mujoco.set_mjcb_contactfilter(compiled.ctypes)
    return True
