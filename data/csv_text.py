"""CSV text of numeric columns, compiled: what ``pandas.DataFrame.to_csv(index=False)`` writes, at tens of ns a value.

pandas writes a float64 with Python's ``repr`` digits: the shortest decimal that reads back as the
same double, the nearest to it where several are as short. `shortest` finds those digits with Ryu
(Ulf Adams, "Ryū: fast float-to-string conversion", PLDI 2018): the double's rounding interval
scaled by a 125-bit power of five, digits removed while the interval's two ends still differ.
The tables are computed here with Python integers, exactly. `write_csv` lays the digits out as
``repr`` does (positional between 1e-4 and 1e16, else ``d.ddde+XX``; ``.0`` after an integer value),
NaN as the empty field, integers in decimal and booleans as ``True``/``False``, as pandas does.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from numba import njit

_INV_BITS = 125  # bits of the scaled powers of five (Ryu's DOUBLE_POW5_INV_BITCOUNT, DOUBLE_POW5_BITCOUNT)


def _pow5bits(e: int) -> int:
    """ceil(log2(5**e)), and 1 for e = 0 (Ryu's pow5bits)."""
    return ((e * 1217359) >> 19) + 1


def _split(value: int) -> tuple[int, int]:
    return value & (2**64 - 1), value >> 64


#: 2**(pow5bits(q) - 1 + 125) / 5**q rounded up, for q = 0..341 (low word, high word)
POW5_INV = np.array([_split((1 << (_pow5bits(q) - 1 + _INV_BITS)) // 5**q + 1) for q in range(342)], np.uint64)
#: 5**i scaled to 125 bits (truncated), for i = 0..325 (low word, high word)
POW5 = np.array([_split(5**i >> (_pow5bits(i) - _INV_BITS) if _pow5bits(i) >= _INV_BITS
                        else 5**i << (_INV_BITS - _pow5bits(i))) for i in range(326)], np.uint64)

_M32 = np.uint64(0xFFFFFFFF)
_U32 = np.uint64(32)
_U64_0 = np.uint64(0)
_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U4 = np.uint64(4)
_U5 = np.uint64(5)
_U10 = np.uint64(10)
_U100 = np.uint64(100)
_U10000 = np.uint64(10000)


@njit(cache=True)
def _mul_shift(m, lo, hi, j):
    """(m * (hi * 2**64 + lo)) >> j for 64 < j < 128: the high bits of a 64 x 128-bit product."""
    a_lo, a_hi = m & _M32, m >> _U32
    # m * lo, 128 bits: only the high word is needed
    b_lo, b_hi = lo & _M32, lo >> _U32
    b00, b01, b10, b11 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
    mid1 = b10 + (b00 >> _U32)
    mid2 = b01 + (mid1 & _M32)
    high0 = b11 + (mid1 >> _U32) + (mid2 >> _U32)
    # m * hi, 128 bits
    b_lo, b_hi = hi & _M32, hi >> _U32
    b00, b01, b10, b11 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
    mid1 = b10 + (b00 >> _U32)
    mid2 = b01 + (mid1 & _M32)
    high2 = b11 + (mid1 >> _U32) + (mid2 >> _U32)
    low2 = (mid2 << _U32) | (b00 & _M32)
    total_lo = low2 + high0
    total_hi = high2 + (_U1 if total_lo < low2 else _U64_0)
    shift = np.uint64(j - 64)
    return (total_hi << (np.uint64(64) - shift)) | (total_lo >> shift)


@njit(cache=True)
def _pow5_factor(value):
    count = 0
    while value % _U5 == _U64_0:
        value = value // _U5
        count += 1
    return count


@njit(cache=True)
def shortest(bits):
    """The shortest round-trip digits of a finite positive double given by its IEEE bits: (digits, exponent)
    with digits * 10**exponent read back as the double, the nearest such where several are as short."""
    mantissa = bits & np.uint64((1 << 52) - 1)
    exponent = np.int64(bits >> np.uint64(52))
    if exponent == 0:
        e2 = 1 - 1023 - 52 - 2
        m2 = mantissa
    else:
        e2 = exponent - 1023 - 52 - 2
        m2 = mantissa | np.uint64(1 << 52)
    accept_bounds = (m2 & _U1) == _U64_0
    mv = _U4 * m2
    mm_shift = np.uint64(1) if (mantissa != _U64_0 or exponent <= 1) else _U64_0
    vm_trailing_zeros = False
    vr_trailing_zeros = False
    if e2 >= 0:
        q = ((e2 * 78913) >> 18) - (1 if e2 > 3 else 0)
        e10 = q
        k = _INV_BITS + _pow5bits_jit(q) - 1
        i = -e2 + q + k
        lo, hi = POW5_INV[q, 0], POW5_INV[q, 1]
        vr = _mul_shift(_U4 * m2, lo, hi, i)
        vp = _mul_shift(_U4 * m2 + _U2, lo, hi, i)
        vm = _mul_shift(_U4 * m2 - _U1 - mm_shift, lo, hi, i)
        if q <= 21:
            if mv % _U5 == _U64_0:
                vr_trailing_zeros = _pow5_factor(mv) >= q
            elif accept_bounds:
                vm_trailing_zeros = _pow5_factor(mv - _U1 - mm_shift) >= q
            else:
                vp -= _U1 if _pow5_factor(mv + _U2) >= q else _U64_0
    else:
        q = ((-e2 * 732923) >> 20) - (1 if -e2 > 1 else 0)
        e10 = q + e2
        i = -e2 - q
        k = _pow5bits_jit(i) - _INV_BITS
        j = q - k
        lo, hi = POW5[i, 0], POW5[i, 1]
        vr = _mul_shift(_U4 * m2, lo, hi, j)
        vp = _mul_shift(_U4 * m2 + _U2, lo, hi, j)
        vm = _mul_shift(_U4 * m2 - _U1 - mm_shift, lo, hi, j)
        if q <= 1:
            vr_trailing_zeros = True
            if accept_bounds:
                vm_trailing_zeros = mm_shift == _U1
            else:
                vp -= _U1
        elif q < 63:
            vr_trailing_zeros = (mv & ((_U1 << np.uint64(q)) - _U1)) == _U64_0
    removed = 0
    last_removed = _U64_0
    if vm_trailing_zeros or vr_trailing_zeros:
        while vp // _U10 > vm // _U10:
            vm_trailing_zeros &= vm % _U10 == _U64_0
            vr_trailing_zeros &= last_removed == _U64_0
            last_removed = vr % _U10
            vr, vp, vm = vr // _U10, vp // _U10, vm // _U10
            removed += 1
        if vm_trailing_zeros:
            while vm % _U10 == _U64_0:
                vr_trailing_zeros &= last_removed == _U64_0
                last_removed = vr % _U10
                vr, vp, vm = vr // _U10, vp // _U10, vm // _U10
                removed += 1
        if vr_trailing_zeros and last_removed == _U5 and vr % _U2 == _U64_0:
            last_removed = np.uint64(4)  # an exact tie: round to even
        up = (vr == vm and (not accept_bounds or not vm_trailing_zeros)) or last_removed >= _U5
        output = vr + (_U1 if up else _U64_0)
    else:
        round_up = False
        # digits go in blocks while the ends still differ: the same digits as one at a time, and round_up is
        # the last digit removed either way
        while vp // _U10000 > vm // _U10000:
            round_up = vr % _U10000 >= np.uint64(5000)
            vr, vp, vm = vr // _U10000, vp // _U10000, vm // _U10000
            removed += 4
        if vp // _U100 > vm // _U100:
            round_up = vr % _U100 >= np.uint64(50)
            vr, vp, vm = vr // _U100, vp // _U100, vm // _U100
            removed += 2
        while vp // _U10 > vm // _U10:
            round_up = vr % _U10 >= _U5
            vr, vp, vm = vr // _U10, vp // _U10, vm // _U10
            removed += 1
        output = vr + (_U1 if (vr == vm or round_up) else _U64_0)
    return output, e10 + removed


@njit(cache=True)
def _pow5bits_jit(e):
    return ((e * 1217359) >> 19) + 1


_SIGN = np.uint64(1 << 63)
_EXPONENT = np.uint64(0x7FF << 52)
_FLOAT, _INTEGER, _BOOLEAN = 0, 1, 2
#: the longest field: a negative subnormal in exponent notation or the most negative int64, and its separator
_FIELD = 26


@njit(cache=True)
def _put_text(text, out, pos):
    for c in text:
        out[pos] = c
        pos += 1
    return pos


@njit(cache=True)
def _put_digits(value, n, dot_after, out, pos):
    """The last ``n`` decimal digits of ``value`` (leading zeros where it has fewer) at ``out[pos:]``, a '.' after
    the first ``dot_after`` of them where 0 < dot_after < n; returns the position after them."""
    where = pos + n
    while value >= _U100 and where - 2 >= pos:
        pair = np.int64(value % _U100)
        value = value // _U100
        where -= 2
        out[where], out[where + 1] = _PAIRS[2 * pair], _PAIRS[2 * pair + 1]
    while where > pos:
        where -= 1
        out[where] = 48 + np.int64(value % _U10)
        value = value // _U10
    if 0 < dot_after < n:
        for i in range(pos + n, pos + dot_after, -1):
            out[i] = out[i - 1]
        out[pos + dot_after] = 46  # '.'
        return pos + n + 1
    return pos + n


@njit(cache=True)
def _n_digits(value):
    n = 1
    while n < 20 and value >= _POW10[n]:
        n += 1
    return n


@njit(cache=True)
def _put_float(bits, out, pos):
    """``repr`` of the double with IEEE bits ``bits`` at ``out[pos:]`` (NaN: nothing); returns the end."""
    negative = (bits & _SIGN) != _U64_0
    magnitude = bits & ~_SIGN
    if magnitude >= _EXPONENT:
        if magnitude > _EXPONENT:
            return pos  # NaN: pandas' empty field
        if negative:
            out[pos] = 45
            pos += 1
        return _put_text(_INF, out, pos)
    if negative:
        out[pos] = 45  # '-'
        pos += 1
    if magnitude == _U64_0:
        return _put_text(_ZERO, out, pos)
    digits, exponent = shortest(magnitude)
    n = _n_digits(digits)
    point = n + exponent  # the value is 0.d1d2...dn * 10**point
    if point < -3 or point > 16:
        pos = _put_digits(digits, n, 1, out, pos)
        out[pos] = 101  # 'e'
        out[pos + 1] = 45 if point - 1 < 0 else 43
        power = np.uint64(abs(point - 1))
        return _put_digits(power, max(2, _n_digits(power)), 0, out, pos + 2)
    if point <= 0:
        out[pos], out[pos + 1] = 48, 46  # '0.'
        pos += 2
        for _ in range(-point):
            out[pos] = 48
            pos += 1
        return _put_digits(digits, n, 0, out, pos)
    if point < n:
        return _put_digits(digits, n, point, out, pos)
    pos = _put_digits(digits, n, 0, out, pos)
    for _ in range(point - n):
        out[pos] = 48
        pos += 1
    out[pos], out[pos + 1] = 46, 48  # '.0'
    return pos + 2


@njit(cache=True)
def _put_integer(value, out, pos):
    if value < 0:
        out[pos] = 45
        pos += 1
        magnitude = np.uint64(-(value + 1)) + _U1
    else:
        magnitude = np.uint64(value)
    return _put_digits(magnitude, _n_digits(magnitude), 0, out, pos)


@njit(cache=True)
def _lines(values, kinds, out, quote_empty):
    """CSV lines of ``values`` (rows x columns, int64: a float column's IEEE bits, an integer or 0/1 boolean
    column's values; ``kinds`` per column) into ``out``; returns the number of bytes written. An empty line
    is written ``""`` where ``quote_empty`` (Python's csv module does, for a one-column NaN)."""
    pos = 0
    rows, columns = values.shape
    for r in range(rows):
        for c in range(columns):
            value = values[r, c]
            if kinds[c] == _FLOAT:
                start = pos
                pos = _put_float(np.uint64(value), out, pos)
                if quote_empty and columns == 1 and pos == start:
                    out[pos], out[pos + 1] = 34, 34
                    pos += 2
            elif kinds[c] == _INTEGER:
                pos = _put_integer(value, out, pos)
            else:
                pos = _put_text(_TRUE if value else _FALSE, out, pos)
            out[pos] = 44 if c + 1 < columns else 10  # ',' or '\n'
            pos += 1
    return pos


_INF = np.frombuffer(b"inf", np.uint8).copy()
_PAIRS = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode(), np.uint8).copy()
_POW10 = np.array([10**k for k in range(20)], np.uint64)
_ZERO = np.frombuffer(b"0.0", np.uint8).copy()
_TRUE = np.frombuffer(b"True", np.uint8).copy()
_FALSE = np.frombuffer(b"False", np.uint8).copy()


def float_text(values: np.ndarray) -> list[str]:
    """Each double's text as `write_csv` writes it (``repr``'s; NaN as the empty string)."""
    values = np.ascontiguousarray(values, np.float64).reshape(-1, 1)
    out = np.empty(len(values) * _FIELD, np.uint8)
    used = _lines(values.view(np.int64), np.array([_FLOAT]), out, False)
    return out[:used].tobytes().decode("ascii").split("\n")[:-1]


def _kind(array: np.ndarray) -> int | None:
    if array.ndim != 1:
        return None
    if array.dtype == np.float64:
        return _FLOAT
    if array.dtype == np.bool_:
        return _BOOLEAN
    if array.dtype.kind == "i" or (array.dtype.kind == "u" and (array.dtype.itemsize < 8 or not array.size
                                                                 or int(array.max()) < 2**63)):
        return _INTEGER
    return None


def write_csv(names: Sequence[str], arrays: Sequence[np.ndarray], path: str | os.PathLike, rows: int = 4096) -> bool:
    """Write columns as ``pandas.DataFrame(dict(zip(names, arrays))).to_csv(path, index=False)`` does, ``rows``
    rows at a time; False (nothing written) where a column is not float64, integer or boolean (pandas
    writes float32 with float32's digits) or a name needs quoting.

    Parameters
    ----------
    names : sequence of str
        Column names, the header line.
    arrays : sequence of numpy.ndarray
        One 1-D array per name, all of one length.
    path : path-like
        The file written (text, '\\n' line ends).
    rows : int
        Rows formatted per block: the working memory is about 26 bytes per value of a block.
    """
    kinds = [_kind(np.asarray(a)) for a in arrays]
    if None in kinds or any(set(str(name)) & set(',"\r\n') for name in names) or len(names) != len(arrays):
        return False
    if not arrays or any(len(a) != len(arrays[0]) for a in arrays):
        return False
    kind_array = np.array(kinds, np.int64)
    n = len(arrays[0])
    block = np.empty((min(rows, n), len(arrays)), np.int64)
    out = np.empty(block.size * _FIELD, np.uint8)
    with open(path, "wb") as stream:
        header = ",".join(map(str, names))
        stream.write((header if header else '""').encode() + b"\n")
        for lo in range(0, n, rows):
            hi = min(lo + rows, n)
            for c, (array, kind) in enumerate(zip(arrays, kinds)):
                part = np.asarray(array)[lo:hi]
                block[: hi - lo, c] = part.view(np.int64) if kind == _FLOAT else part
            used = _lines(block[: hi - lo], kind_array, out, True)
            stream.write(out[:used].data)
    return True
