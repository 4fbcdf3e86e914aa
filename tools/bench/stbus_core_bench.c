// Micro-benchmark of the stbus_core codec; prints "name packets_per_second" lines.
// One "packet" is one instruction packet built, or for parse_sync_read_16 one burst of
// 16 back-to-back status replies parsed. usage: stbus_core_bench [seconds_per_case]
#define _POSIX_C_SOURCE 199309L  // clock_gettime under -std=c99

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "stbus_core.h"

#define N_SERVOS 16

static volatile unsigned sink;  // keeps the work from being optimised away

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static uint8_t ids[N_SERVOS], rows[N_SERVOS * STBUS_MOVE_LEN], replies[N_SERVOS * 8];
static size_t replies_len;

static unsigned build_ping(unsigned i) {
    uint8_t out[8];
    return (unsigned)stbus_build_ping(out, sizeof out, (uint8_t)(1 + i % 200)) + out[5];
}

static unsigned build_move(unsigned i) {
    uint8_t out[16];
    return (unsigned)stbus_build_move(out, sizeof out, 1, (int32_t)(i % 4096) - 2048, 1000, 50) + out[13];
}

static unsigned build_sync_write(unsigned i) {
    uint8_t out[STBUS_MAX_PACKET];
    for (int k = 0; k < N_SERVOS; k++) {  // new targets each cycle, as a control loop would
        stbus_move_payload(rows + k * STBUS_MOVE_LEN, (int32_t)((i + (unsigned)k) % 4096), 1000, 50);
    }
    int n = stbus_build_sync_write(out, sizeof out, STBUS_MOVE_ADDR, STBUS_MOVE_LEN, ids, N_SERVOS, rows);
    return (unsigned)n + out[n - 1];
}

static unsigned parse_sync_read(unsigned i) {
    uint8_t data[N_SERVOS * 2], err[N_SERVOS], found[N_SERVOS];
    (void)i;
    int n = stbus_parse_sync_read(replies, replies_len, ids, N_SERVOS, 2, data, err, found);
    return (unsigned)n + data[3];
}

static void run(const char *name, unsigned (*fn)(unsigned), double seconds) {
    unsigned count = 0, batch = 1000;
    double t0 = now(), t;
    do {
        for (unsigned k = 0; k < batch; k++) {
            sink += fn(count + k);
        }
        count += batch;
        t = now() - t0;
    } while (t < seconds);
    printf("%s %.0f\n", name, count / t);
}

int main(int argc, char **argv) {
    double seconds = argc > 1 ? atof(argv[1]) : 0.5;
    for (int k = 0; k < N_SERVOS; k++) {
        ids[k] = (uint8_t)(k + 1);
        uint8_t pos[2] = {(uint8_t)(k * 16), 0x08};
        // Each servo's status reply: FF FF id 04 00 pos_lo pos_hi chk.
        replies_len += (size_t)stbus_build(replies + replies_len, sizeof replies - replies_len,
            ids[k], 0, pos, 2);
    }
    run("build_ping", build_ping, seconds);
    run("build_move", build_move, seconds);
    run("build_sync_write_16", build_sync_write, seconds);
    run("parse_sync_read_16", parse_sync_read, seconds);
    return 0;
}
