# Integer parsing exactly as Rust's str::parse::<i8/u8/u16>() does it:
# optional '+' (or '-' for signed types), then ASCII digits only.
# Anything else, or a value outside the type, is None; callers range-check.

def parse_int(text, kind="i32"):
    # kind: "i" (signed) or "u", then the width in bits.
    signed = kind[0] == "i"
    hi = (1 << (int(kind[1:]) - signed)) - 1
    lo = -hi - 1 if signed else 0
    if not isinstance(text, str) or not text:
        return None
    neg = False
    i = 0
    c = text[0]
    if c == "+":
        i = 1
    elif c == "-" and signed:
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


def id_list(text):
    # "1,2,5" -> [1, 2, 5]: ST3215 ids 1-253, each once, in the given order;
    # "" -> []; anything else None.
    if not isinstance(text, str):
        return None
    out = []
    if text:
        for part in text.split(","):
            v = parse_int(part.strip(), "u8")
            if v is None or v < 1 or v > 253 or v in out:
                return None
            out.append(v)
    return out
