"""Golden ST3215 vectors as test cases, shared by the ctypes tests and the C test.

`python3 tools/gen_stbus_vectors.py VECTORS.json OUT.h` writes a C header of the cases
for tests/c/test_stbus_core.c. Importing gives tx_cases() / rx_cases() to pytest.
"""
import json
import sys

INST = {0x01: "ping", 0x02: "read", 0x03: "write", 0x04: "reg_write", 0x05: "action",
        0x82: "sync_read", 0x83: "sync_write"}

# The "decoded" field of this vector is a naive decode of the first FF FF it meets
# (id 0xFF, checksum bad); its description says a parser must resynchronise instead,
# which finds the genuine reply that follows the garbage.
RESYNC_EXPECT = {"rx_resync_garbage_prefix": [{"id": 1, "error": 0, "params": "00 08"}]}


def hexbytes(s):
    return bytes.fromhex(s) if s else b""


def as_list(x):
    if x is None:
        return []
    return x if isinstance(x, list) else [x]


def load(path):
    with open(path) as f:
        return json.load(f)["vectors"]


def _move_fields(fields):
    """(pos, speed, acc) of a WritePosEx payload, from the decoded register fields."""
    return (fields["GOAL_POSITION"]["sign_magnitude_bit15"],
            fields["GOAL_SPEED"]["sign_magnitude_bit15"], fields["ACC"]["raw"])


def tx_cases(vectors):
    out = []
    for v in vectors:
        decoded = v.get("decoded", {}).get("tx", [])
        for j, hx in enumerate(as_list(v["tx"])):
            golden = hexbytes(hx)
            if j < len(decoded):
                d = decoded[j]
                case = {"id": d["id"], "inst": int(d["instruction"].split()[0], 16),
                        "params": hexbytes(d["params"])}
            else:  # no decoded fields (id-change vector): take them from the layout
                case = {"id": golden[2], "inst": golden[4], "params": golden[5:-1]}
                d = {}
            case.update(name="%s[%d]" % (v["name"], j), golden=golden,
                        kind=INST[case["inst"]], move=None, sync=None)
            w = d.get("write")
            if w and w["address"] == 41 and len(case["params"]) == 8:
                case["move"] = _move_fields(w["fields"])
            sw = d.get("sync_write")
            if sw:
                case["sync"] = {"addr": sw["start_address"], "len": sw["data_length"],
                                "ids": [e["id"] for e in sw["entries"]],
                                "data": b"".join(hexbytes(e["data"]) for e in sw["entries"]),
                                "moves": [_move_fields(e["fields"]) for e in sw["entries"]]}
            sr = d.get("sync_read")
            if sr:
                case["sync"] = {"addr": sr["start_address"], "len": sr["data_length"],
                                "ids": sr["ids"]}
            out.append(case)
    return out


def rx_cases(vectors):
    """One case per reply buffer: what was asked, and the replies a parser must find."""
    out = []
    for v in vectors:
        txs = tx_cases([v])
        rxs = as_list(v["rx"])
        decoded = v.get("decoded", {}).get("rx", [])
        if not rxs:
            if "decoded" in v and txs[0]["id"] != 0xFE:
                rxs = [""]  # a unicast request that got no answer
            else:
                continue  # broadcast without reply, or replies not captured
        for j, hx in enumerate(rxs):
            req = txs[j]
            kind = req["kind"]
            case = {"name": "%s[%d]" % (v["name"], j), "buf": hexbytes(hx),
                    "expect_id": -1 if req["id"] == 0xFE else req["id"],
                    "expect_params": 0, "sync": None}
            if kind == "read":
                case["expect_params"] = req["params"][1]
            elif kind == "sync_read":
                case["sync"] = req["sync"]
                case["expect_params"] = req["sync"]["len"]
            good = RESYNC_EXPECT.get(v["name"])
            if good is None:
                good = [d for d in decoded if d["checksum_ok"] and d["length_ok"]]
                if len(rxs) > 1:
                    good = good[j:j + 1]
            case["replies"] = [(d["id"], d["error"], hexbytes(d["params"])) for d in good]
            bad_sum = any(not d["checksum_ok"] for d in decoded)
            case["fail"] = None if case["replies"] else ("CHECKSUM" if bad_sum else "NONE")
            out.append(case)
    return out


def _c_bytes(b):
    return "{%s}" % ", ".join("0x%02X" % x for x in b) if b else "{0}"


def header(vectors):
    lines = ["// Generated from tests/data/st3215_vectors.json by tools/gen_stbus_vectors.py.",
             "#include <stddef.h>", "#include <stdint.h>", ""]
    arr = []

    def blob(name, b):
        lines.append("static const uint8_t %s[] = %s;" % (name, _c_bytes(b)))
        return name

    for i, c in enumerate(tx_cases(vectors)):
        g = blob("tx%d_golden" % i, c["golden"])
        p = blob("tx%d_params" % i, c["params"])
        mv = c["move"] or (0, 0, 0)
        s = c["sync"] or {"addr": 0, "len": 0, "ids": []}
        ids = blob("tx%d_ids" % i, bytes(s["ids"]))
        data = blob("tx%d_data" % i, s.get("data", b""))
        moves = s.get("moves") or []
        mvs = "tx%d_moves" % i
        lines.append("static const int32_t %s[][3] = {%s};" % (
            mvs, ", ".join("{%d, %d, %d}" % m for m in moves) or "{0, 0, 0}"))
        arr.append('    {"%s", 0x%02X, 0x%02X, %s, %d, %s, %d, %d, {%d, %d, %d}, %d, %d, %s, %d, %s, %s, %d},'
                   % (c["name"], c["id"], c["inst"], p, len(c["params"]), g, len(c["golden"]),
                      c["move"] is not None, mv[0], mv[1], mv[2], s["addr"], s["len"], ids,
                      len(s["ids"]), data, mvs, len(moves)))
    lines += ["", "typedef struct {", "    const char *name;", "    uint8_t id, inst;",
              "    const uint8_t *params;", "    size_t n_params;", "    const uint8_t *golden;",
              "    size_t n_golden;", "    int is_move;", "    int32_t move[3];  // pos, speed, acc",
              "    uint8_t sync_addr, sync_len;", "    const uint8_t *sync_ids;",
              "    size_t n_sync_ids;", "    const uint8_t *sync_data;",
              "    const int32_t (*sync_moves)[3];", "    size_t n_sync_moves;", "} tx_case_t;",
              "", "static const tx_case_t TX_CASES[] = {"] + arr + ["};", ""]
    arr = []
    for i, c in enumerate(rx_cases(vectors)):
        buf = blob("rx%d_buf" % i, c["buf"])
        reps = []
        for k, (rid, err, params) in enumerate(c["replies"]):
            reps.append("{%d, %d, rx%d_r%d, %d}" % (rid, err, i, k, len(params)))
            blob("rx%d_r%d" % (i, k), params)
        lines.append("static const reply_t rx%d_replies[] = {%s};" % (i, ", ".join(reps) or "{0, 0, NULL, 0}"))
        s = c["sync"] or {"ids": [], "len": 0}
        ids = blob("rx%d_ids" % i, bytes(s["ids"]))
        arr.append('    {"%s", %s, %d, %d, %d, rx%d_replies, %d, %d, %s, %d, %d, "%s"},'
                   % (c["name"], buf, len(c["buf"]), c["expect_id"], c["expect_params"], i,
                      len(c["replies"]), c["sync"] is not None, ids, len(s["ids"]), s["len"],
                      c["fail"] or ""))
    lines.insert(4, "typedef struct { uint8_t id, error; const uint8_t *params; size_t n_params; } reply_t;\n")
    lines += ["typedef struct {", "    const char *name;", "    const uint8_t *buf;", "    size_t n;",
              "    int expect_id, expect_params;", "    const reply_t *replies;", "    size_t n_replies;",
              "    int is_sync;", "    const uint8_t *sync_ids;", "    size_t n_sync_ids;",
              "    uint8_t sync_len;", "    const char *fail;  // expected reason when no reply, or \"\"",
              "} rx_case_t;", "", "static const rx_case_t RX_CASES[] = {"] + arr + ["};", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: gen_stbus_vectors.py VECTORS.json OUT.h")
    text = header(load(sys.argv[1]))
    with open(sys.argv[2], "w") as f:
        f.write(text)
