// ST3215 / STS3215 bus-servo packet codec: portable C99, no MicroPython, no malloc.
// Packets are built into caller buffers (inputs must not overlap them); parsers only
// point into the buffer they scan.
#ifndef STBUS_CORE_H
#define STBUS_CORE_H

#include <stddef.h>
#include <stdint.h>

#define STBUS_BROADCAST_ID (0xFE)
#define STBUS_MAX_ID (0xFD)          // highest id a servo can answer from
#define STBUS_MAX_PARAMS (253)       // LEN byte = params + 2
#define STBUS_MAX_PACKET (4 + 255)   // FF FF ID LEN + LEN bytes

#define STBUS_INST_PING (0x01)
#define STBUS_INST_READ (0x02)
#define STBUS_INST_WRITE (0x03)
#define STBUS_INST_REG_WRITE (0x04)
#define STBUS_INST_ACTION (0x05)
#define STBUS_INST_SYNC_READ (0x82)
#define STBUS_INST_SYNC_WRITE (0x83)

// WritePosEx: one WRITE at acc (41) of acc, pos, time(=0), speed.
#define STBUS_MOVE_ADDR (41)
#define STBUS_MOVE_LEN (7)

// Negative results. Parser failures are ordered: when nothing valid is found the
// most specific reason seen is reported (CHECKSUM > ID > INCOMPLETE > LENGTH > NONE).
#define STBUS_E_ARG (-1)         // bad argument (id, address, sizes)
#define STBUS_E_SPACE (-2)       // output buffer too small
#define STBUS_E_NONE (-3)        // no packet header at all (e.g. timeout)
#define STBUS_E_LENGTH (-4)      // header found but LEN impossible or not the expected one
#define STBUS_E_INCOMPLETE (-5)  // a plausible packet runs past the end of the buffer
#define STBUS_E_ID (-6)          // valid packet, but from another id
#define STBUS_E_CHECKSUM (-7)    // candidate packet with a bad checksum

// ~(sum of bytes) & 0xFF, over ID..last param.
uint8_t stbus_checksum(const uint8_t *p, size_t n);

// Generic instruction packet FF FF id LEN inst params CHK. Returns its length or < 0.
int stbus_build(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
    const uint8_t *params, size_t n_params);

int stbus_build_ping(uint8_t *out, size_t cap, uint8_t id);
int stbus_build_read(uint8_t *out, size_t cap, uint8_t id, uint8_t addr, uint8_t len);
int stbus_build_write(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
    const uint8_t *data, size_t n);
int stbus_build_reg_write(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
    const uint8_t *data, size_t n);
int stbus_build_action(uint8_t *out, size_t cap, uint8_t id);

// data holds n_ids rows of data_len bytes, row k for ids[k].
int stbus_build_sync_write(uint8_t *out, size_t cap, uint8_t addr, uint8_t data_len,
    const uint8_t *ids, size_t n_ids, const uint8_t *data);
int stbus_build_sync_read(uint8_t *out, size_t cap, uint8_t addr, uint8_t data_len,
    const uint8_t *ids, size_t n_ids);

// Sign-magnitude with the sign at bit `sign_bit` (15 position/speed/current,
// 10 load, 11 offset). Encode clamps the magnitude to the bits below the sign.
uint16_t stbus_sm_encode(int32_t value, unsigned sign_bit);
// Decode clears only the sign bit, as the vendor SDK does.
int32_t stbus_sm_decode(uint16_t raw, unsigned sign_bit);

// 7-byte WritePosEx payload: acc, pos (bit 15 sign), 0, 0, speed (bit 15 sign).
void stbus_move_payload(uint8_t out[STBUS_MOVE_LEN], int32_t pos, int32_t speed, uint8_t acc);
// WRITE of the move payload at address 41.
int stbus_build_move(uint8_t *out, size_t cap, uint8_t id, int32_t pos, int32_t speed, uint8_t acc);

typedef struct {
    size_t start;            // offset of the FF FF header in the scanned buffer
    const uint8_t *params;   // points into the scanned buffer
    uint8_t id;
    uint8_t error;           // raw error byte; any non-zero value is a servo fault
    uint8_t n_params;
} stbus_status_t;

// Scan buf for the first valid status packet, resynchronising on FF FF after garbage.
// expect_id < 0 accepts any id; expect_params < 0 accepts any length.
// Returns the bytes consumed (end of that packet) or a STBUS_E_* value.
int stbus_parse_status(const uint8_t *buf, size_t n, int expect_id, int expect_params,
    stbus_status_t *st);

// Back-to-back replies to SYNC_READ(ids, data_len), in list order; a missing servo is
// skipped. found[k] = 1 and data[k*data_len..] / err[k] set when ids[k] answered.
// Returns how many answered, or STBUS_E_ARG.
int stbus_parse_sync_read(const uint8_t *buf, size_t n, const uint8_t *ids, size_t n_ids,
    uint8_t data_len, uint8_t *data, uint8_t *err, uint8_t *found);

// The same replies, located in place for a caller that decodes them from buf itself
// (no copy): offs[k] = offset of ids[k]'s params in buf (its error byte is at
// offs[k] - 1), or -1 when it did not answer. Returns how many answered, or STBUS_E_ARG.
int stbus_parse_sync_offsets(const uint8_t *buf, size_t n, const uint8_t *ids, size_t n_ids,
    uint8_t data_len, int *offs);

#endif // STBUS_CORE_H
