# Integer parsing exactly as Rust's str::parse::<i8/u8/u16>() does it:
# optional '+' (or '-' for signed types), then ASCII digits only.
# Anything else, or a value outside the type, is None; callers range-check.

_TYPES = {
    "i8": (-128, 127),
    "u8": (0, 255),
    "i16": (-32768, 32767),
    "u16": (0, 65535),
    "u32": (0, 4294967295),
}


def parse_int(text, kind="i32"):
    if kind == "i32":
        lo, hi = -2147483648, 2147483647
    else:
        lo, hi = _TYPES[kind]
    if not isinstance(text, str) or not text:
        return None
    neg = False
    i = 0
    c = text[0]
    if c == "+":
        i = 1
    elif c == "-" and lo < 0:
        neg = True
        i = 1
    if i == len(text):
        return None
    v = 0
    for ch in text[i:]:
        d = ord(ch) - 48
        if d < 0 or d > 9:
            return None
        v = v * 10 + d
        if v > hi + 1:  # stop early on huge inputs
            return None
    if neg:
        v = -v
    if v < lo or v > hi:
        return None
    return v
