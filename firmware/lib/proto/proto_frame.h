// Framing: plain lines "text\n" and framed lines "$SS text*CCCC\n" (CRC-16 of "SS text"), in and out.
#ifndef PROTO_FRAME_H
#define PROTO_FRAME_H

#include <stddef.h>
#include <stdint.h>

#include "proto_rom.h"

// Sequence field of a line: 0..255 is a framed request or its reply; the others are markers.
#define PROTO_SEQ_PLAIN (-1)    // unframed line
#define PROTO_SEQ_ASYNC (-2)    // "$!! ..." asynchronous message from the device
#define PROTO_SEQ_UNKNOWN (-3)  // "$?? ..." reply to a framed line whose seq could not be read

#define PROTO_FRAME_OVERHEAD 9  // "$SS " + "*CCCC" around the text (newline not counted)

// Result of proto_frame_parse (lengths in bytes; payload points into the line).
struct ProtoFrame {
    int16_t seq;          // as above; for a bad frame, the seq if its two hex digits were readable
    const char* payload;  // the text between "$SS " and "*", or the whole plain line
    size_t len;           // payload length
    uint16_t crc;         // CRC the frame should carry (valid when the frame shape was right)
};

// What proto_frame_parse found; framing knows no command, so it has its own codes.
enum ProtoFrameResult {
    PROTO_FRAME_OK = 0,       // plain line, or framed with a matching CRC
    PROTO_FRAME_BAD = 1,      // starts with '$' but is not "$SS text*CCCC"
    PROTO_FRAME_BAD_CRC = 2,  // well formed, wrong CRC
};

// Splits a line (without newline) into seq and payload and checks the CRC. Accepts the "!!" and
// "??" markers as seq. Returns a ProtoFrameResult.
uint8_t proto_frame_parse(const char* line, size_t len, ProtoFrame* frame);

// The seq a reply to this line must carry: PLAIN for plain lines, the two hex digits after '$'
// if readable, else UNKNOWN (also for no bytes at all: a line lost whole). Works on a truncated
// (overlong) line too.
int16_t proto_frame_seq(const char* line, size_t len);

// Output sink: called with consecutive pieces of the line being written.
typedef void (*ProtoPutFn)(void* ctx, const char* data, size_t len);

// A line being written piece by piece with a running CRC: no line buffer needed.
struct ProtoOut {
    ProtoPutFn put;
    void* ctx;
    uint16_t crc;
    int16_t seq;
};

// Starts a line: writes "$SS " (framed seq or marker) or nothing (PROTO_SEQ_PLAIN).
void proto_out_begin(ProtoOut* out, ProtoPutFn put, void* ctx, int16_t seq);

// Appends text to the line.
void proto_out_mem(ProtoOut* out, const char* data, size_t len);
void proto_out_str(ProtoOut* out, const char* text);
void proto_out_char(ProtoOut* out, char c);
void proto_out_u32(ProtoOut* out, uint32_t v);
void proto_out_i32(ProtoOut* out, int32_t v);
void proto_out_float(ProtoOut* out, float v, uint8_t decimals);  // proto_format_float's format
void proto_out_hex16(ProtoOut* out, uint16_t v);                 // 4 upper-case hex digits
void proto_out_rom(ProtoOut* out, const char* rom_text);         // a NUL-terminated PROTO_ROM string

// Appends a string literal kept in flash (PROTO_ROM), not in RAM: PROTO_OUT_LIT(out, "ok ").
#define PROTO_OUT_LIT(out, text)                        \
    do {                                                \
        static const char proto_lit_[] PROTO_ROM = text; \
        proto_out_rom((out), proto_lit_);               \
    } while (0)

// Ends the line: "*CCCC\n" when framed, "\n" when plain.
void proto_out_end(ProtoOut* out);

// A sink into a fixed buffer (ctx of proto_buf_put); overflow is sticky.
struct ProtoBuf {
    char* data;
    size_t cap;
    size_t len;
    uint8_t overflow;
};

// ProtoPutFn appending to a ProtoBuf.
void proto_buf_put(void* ctx, const char* data, size_t len);

// Builds a whole line around payload into out; returns its length (newline included) or 0 if
// it does not fit in cap bytes.
size_t proto_frame_build(char* out, size_t cap, int16_t seq, const char* payload, size_t len);

#endif
