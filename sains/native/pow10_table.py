"""Writes ``pow10_table.h``: the powers of ten of ``floatrepr.c``, from exact integers.

    python sains/native/pow10_table.py > sains/native/pow10_table.h

For each k from K_MIN to K_MAX, 10^k = beta 2^r with 2^127 <= beta < 2^128 (r = floor(log2 10^k) - 127),
and the entry is g = ceil(beta), a 128-bit overestimate of 10^k that the rounding to odd of Schubfach
(R. Giulietti, "The Schubfach way to render doubles", 2020) is proved with.  ``tests/test_native.py``
checks that the header is this script's output.
"""

from __future__ import annotations

#: the exponents of ten a double's shortest decimal needs: -k with k = floor(log10 2^q), q in [-1074, 971]
K_MIN, K_MAX = -292, 324


def entry(k: int) -> int:
    """ceil(10^k / 2^r), r = floor(log2 10^k) - 127: in [2^127, 2^128)."""
    num, den = (10 ** k, 1) if k >= 0 else (1, 10 ** -k)
    # floor(log2 10^k): for k < 0, -ceil(log2 10^-k) = -bit_length(10^-k - 1), 10^-k being no power of two
    r = (num.bit_length() - 1 if k >= 0 else -(den - 1).bit_length()) - 127
    if r >= 0:
        den <<= r
    else:
        num <<= -r
    return -(-num // den)


def text() -> str:
    lines = ["/* The powers of ten of floatrepr.c: {hi, lo} of ceil(10^k 2^-r), 2^127 <= it < 2^128.",
             " * Written by sains/native/pow10_table.py (tests/test_native.py checks it); do not edit. */",
             "", f"#define POW10_K_MIN ({K_MIN})", f"#define POW10_K_MAX {K_MAX}", "",
             "static const uint64_t POW10[POW10_K_MAX - POW10_K_MIN + 1][2] = {"]
    for k in range(K_MIN, K_MAX + 1):
        g = entry(k)
        assert 1 << 127 <= g < 1 << 128, k
        lines.append(f"    {{0x{g >> 64:016X}u, 0x{g & ((1 << 64) - 1):016X}u}}, /* {k} */")
    lines += ["};", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(text(), end="")
