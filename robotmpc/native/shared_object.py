"""Native code: a shared object checked before it is mapped, loaded, and called.

`check_shared_object` reads an object's bytes with the stdlib (struct)
before anything maps it: an ELF shared object of this process's class, byte
order and machine, whose headers, segments and sections all lie inside the
file (a truncated object is mapped past its end and the process dies of
SIGBUS on first touch), exporting the functions asked for. `GuardedLibrary`
is the `ctypes.CDLL` `robotmpc.native.manifest.load_library` returns: a symbol it
lacks is the loader's error naming the file, not an AttributeError traceback.

A `NativeFunction` wraps one flat entry point (``<symbol>_flat``, see
`robotmpc.native.model_codegen`): it owns one C-ordered float64 buffer per input and
output, computes their addresses once, and calls through ctypes with those
addresses. Loading an input is one copy; the foreign call passes plain ints.
"""

from __future__ import annotations

import ctypes
import functools
import struct
import sys
from collections.abc import Callable, Iterable

import numpy as np

from ..model import contract

_F64 = np.dtype(np.float64)
_ET_DYN, _PT_LOAD, _SHT_NOBITS, _SHT_DYNSYM, _STT_FUNC = 3, 1, 8, 11, 2
_MACHINES = {3: "x86", 8: "MIPS", 20: "PowerPC", 21: "PowerPC64", 22: "S/390", 40: "ARM", 62: "x86-64", 183: "AArch64"}
_MACHINES |= {243: "RISC-V", 258: "LoongArch"}


class SharedObjectError(ValueError):
    """Why a shared object must not be mapped, as a predicate of it ("is
    truncated: ..."); `robotmpc.native.manifest` names the file and what to do."""


@functools.cache
def process_elf() -> tuple[int, int, int | None]:
    """This process's ELF class, data encoding and machine.

    Returns
    -------
    (int, int, int or None)
        EI_CLASS (1: 32-bit, 2: 64-bit), EI_DATA (1: little-endian, 2:
        big-endian) and e_machine, read from the running executable; the
        machine is None where the executable cannot be read.
    """
    cls, enc = (2 if struct.calcsize("P") == 8 else 1), (1 if sys.byteorder == "little" else 2)
    try:
        with open("/proc/self/exe", "rb") as fh:
            head = fh.read(20)
    except OSError:
        return cls, enc, None
    if len(head) < 20 or head[:4] != b"\x7fELF" or head[4] != cls or head[5] != enc:
        return cls, enc, None
    return cls, enc, struct.unpack_from("<H" if enc == 1 else ">H", head, 18)[0]


def _machine(code: int) -> str:
    return _MACHINES.get(code, f"machine {code}")


def _within(offset: int, length: int, size: int, what: str) -> None:
    if offset + length > size:
        raise SharedObjectError(f"is truncated: {what} ends at byte {offset + length}, the file has {size}")


def check_shared_object(data: bytes, symbols: Iterable[str] = ()) -> set[str]:
    """Check the bytes of a shared object before it is mapped.

    Parameters
    ----------
    data : bytes
        The whole file.
    symbols : iterable of str
        Functions it must export (defined, global or weak, in ``.dynsym``).

    Returns
    -------
    set of str
        The functions it exports.

    Raises
    ------
    SharedObjectError
        If it is not an ELF shared object of this process's class, byte order
        and machine, a header, segment or section lies past the end of the
        file, it has no dynamic symbol table, or a symbol is not exported.
    """
    size = len(data)
    if size == 0:
        raise SharedObjectError("is empty (0 bytes)")
    if size < 16 or data[:4] != b"\x7fELF":
        raise SharedObjectError(f"is not an ELF shared object ({size} bytes starting {data[:4]!r})")
    cls, enc, machine = process_elf()
    if data[4] != cls:
        raise SharedObjectError(f"is a {'64' if data[4] == 2 else '32'}-bit object, this process is {32 * cls}-bit")
    if data[5] != enc:
        raise SharedObjectError("has the other byte order than this process")
    e, wide = ("<" if enc == 1 else ">"), cls == 2
    header = e + ("HHIQQQIHHHHHH" if wide else "HHIIIIIHHHHHH")
    _within(16, struct.calcsize(header), size, "the ELF header")
    etype, emachine, _, _, phoff, shoff, _, _, phentsize, phnum, shentsize, shnum, _ = struct.unpack_from(
        header, data, 16
    )
    if etype != _ET_DYN:
        raise SharedObjectError(f"is not a shared object (ELF type {etype})")
    if machine is not None and emachine != machine:
        raise SharedObjectError(f"is built for {_machine(emachine)}, this process runs on {_machine(machine)}")
    ph, sh = e + ("IIQQQQQQ" if wide else "IIIIIIII"), e + ("IIQQQQIIQQ" if wide else "IIIIIIIIII")
    if phnum == 0 or phentsize != struct.calcsize(ph) or shnum == 0 or shentsize != struct.calcsize(sh):
        raise SharedObjectError("has malformed program or section header tables")
    _within(phoff, phnum * phentsize, size, "the program header table")
    _within(shoff, shnum * shentsize, size, "the section header table")
    loads = 0
    for i, f in enumerate(struct.iter_unpack(ph, data[phoff : phoff + phnum * phentsize])):
        ptype, offset, filesz = (f[0], f[2], f[5]) if wide else (f[0], f[1], f[4])
        loads += ptype == _PT_LOAD
        if filesz:
            _within(offset, filesz, size, f"segment {i}")
    if not loads:
        raise SharedObjectError("has no loadable segment")
    sections = []
    for i, f in enumerate(struct.iter_unpack(sh, data[shoff : shoff + shnum * shentsize])):
        stype, offset, length, link, entsize = f[1], f[4], f[5], f[6], f[9]
        if stype not in (0, _SHT_NOBITS):
            _within(offset, length, size, f"section {i}")
        sections.append((stype, offset, length, link, entsize))
    exported = _exported_functions(data, sections, e, wide)
    missing = sorted(set(symbols) - exported)
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise SharedObjectError(f"does not export {missing[0]}{more}")
    return exported


def _exported_functions(data: bytes, sections: list, e: str, wide: bool) -> set[str]:
    """Names of the functions defined in the ``.dynsym`` of ``data``."""
    dynsym = [s for s in sections if s[0] == _SHT_DYNSYM]
    if not dynsym:
        raise SharedObjectError("has no dynamic symbol table")
    _, offset, length, link, entsize = dynsym[0]
    sym = e + ("IBBHQQ" if wide else "IIIBBH")
    if entsize != struct.calcsize(sym) or link >= len(sections):
        raise SharedObjectError("has a malformed dynamic symbol table")
    strtab = data[sections[link][1] : sections[link][1] + sections[link][2]]
    names = set()
    for f in struct.iter_unpack(sym, data[offset : offset + length - length % entsize]):
        name, info, shndx = (f[0], f[1], f[3]) if wide else (f[0], f[3], f[5])
        if shndx and info & 0xF == _STT_FUNC and info >> 4 in (1, 2) and name < len(strtab):
            end = strtab.find(b"\0", name)
            names.add(strtab[name : end if end >= 0 else len(strtab)].decode("ascii", "replace"))
    return names


class GuardedLibrary(ctypes.CDLL):
    """A `ctypes.CDLL` whose missing symbol raises ``missing(name)``.

    Parameters
    ----------
    path : str
        The shared object (checked beforehand: `check_shared_object`).
    missing : callable
        Makes the exception for a symbol the library lacks
        (`robotmpc.native.manifest.MissingSymbolError`: a GeneratedCodeError naming
        the file, and an AttributeError, so ``hasattr`` still works).
    """

    def __init__(self, path: str, missing: Callable[[str], Exception]):
        self._missing = missing
        super().__init__(path)

    def __getitem__(self, name):
        try:
            return super().__getitem__(name)
        except AttributeError:
            raise self._missing(name) from None


# The input contract's bound per input name of the arm's functions (robotmpc.model.contract);
# the state's is per component, [angle, rate] repeated per joint (`_bound_for`).
BOUNDS = {
    "x": contract.STATE_BOUND,
    "u": contract.TORQUE_BOUND,
    "q": contract.ANGLE_BOUND,
    "dq": contract.RATE_BOUND,
    "ddq": contract.ACCEL_BOUND,
}


def _bound_for(name: str, shape: tuple) -> np.ndarray | None:
    """The contract's bound of input ``name`` at ``shape``, elementwise (None: unbounded)."""
    if name not in BOUNDS:
        return None
    if name == "x" and len(shape) == 1 and shape[0] % 2 == 0:
        return contract.state_bound(shape[0] // 2)
    return np.broadcast_to(BOUNDS[name], shape)


_ERRORS = {
    1: (ValueError, "input contains NaN or inf"),
    2: (FloatingPointError, "result is not finite (state far outside the model's range?)"),
    3: (RuntimeError, "generated function reported an error"),
}


class NativeFunction:
    """One flat C entry point with its preallocated input/output buffers."""

    __slots__ = ("name", "fn", "ins", "outs", "in_names", "addresses", "bounds", "bound_arrays")

    def __init__(self, lib, spec: dict, name: str):
        from .errors import GeneratedCodeError

        self.name = name
        where = getattr(lib, "_name", lib)
        try:
            self.fn = getattr(lib, spec["flat_symbol"])
        except GeneratedCodeError:
            raise
        except (AttributeError, KeyError, TypeError) as exc:
            raise GeneratedCodeError(
                f"{where} lacks the entry point of {name} ({exc}): it is not the library its manifest "
                f'describes; delete it and run `robotmpc codegen`, or load with build="auto"'
            ) from None
        try:
            shapes_in = [tuple(int(n) for n in s) for _, s in spec["inputs"]]
            self.in_names = [str(n) for n, _ in spec["inputs"]]
            self.ins = [np.zeros(s) for s in shapes_in]
            self.outs = [np.zeros(tuple(int(n) for n in s)) for _, s in spec["outputs"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise GeneratedCodeError(
                f"the manifest's shapes of {name} for {where} are malformed ({exc}): run `robotmpc codegen`"
            ) from None
        self.fn.argtypes = [ctypes.c_void_p] * (len(self.ins) + len(self.outs))
        self.fn.restype = ctypes.c_int
        self.addresses = [a.ctypes.data for a in self.ins + self.outs]
        # Per input, its bound repeated per element (a plain list: checked in
        # Python at ~0.1 us per element, cheaper than numpy's reductions).
        self.bound_arrays = [_bound_for(n, buf.shape) for n, buf in zip(self.in_names, self.ins)]
        self.bounds = [None if b is None else b.ravel().tolist() for b in self.bound_arrays]

    def load(self, index: int, value) -> None:
        """Copy input ``index`` into its buffer after the input contract's
        checks (`robotmpc.model.contract`: kind, shape, finite, bounded)."""
        buf = self.ins[index]
        # Fast path for the common case (an ndarray of the right shape); the
        # explicit shape check keeps numpy broadcasting from accepting a
        # scalar or a (1,) array in place of a vector.
        if type(value) is not np.ndarray or value.dtype is not _F64 or value.shape != buf.shape:
            value = contract.real_array(self.in_names[index], value, buf.shape)
        bounds = self.bounds[index]
        if bounds is not None:
            for v, b in zip(value.tolist() if value.ndim == 1 else value.ravel().tolist(), bounds):
                if not -b <= v <= b:  # also NaN
                    contract.real_array(self.in_names[index], value, buf.shape, self.bound_arrays[index])
        buf[...] = value

    def call(self) -> None:
        rc = self.fn(*self.addresses)
        if rc:
            exc, msg = _ERRORS.get(rc, (RuntimeError, f"unknown error code {rc}"))
            raise exc(f"{self.name}: {msg}")


def deliver(buf: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """A copy of output ``buf``, or ``buf`` copied into ``out`` (a float64
    array of its shape, else a ValueError)."""
    if out is None:
        return buf.copy()
    if type(out) is not np.ndarray or out.shape != buf.shape or out.dtype is not _F64:
        raise ValueError(f"out must be a float64 ndarray of shape {buf.shape}, got {out!r:.60}")
    out[...] = buf
    return out
