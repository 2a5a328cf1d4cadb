// Frame parse and build, and the streaming line writer with its running CRC.
#include "proto_frame.h"

#include <string.h>

#include "proto_crc16.h"
#include "proto_text.h"

// Upper-case hex digit of the low nibble of v.
static char proto_frame_hex_digit(uint16_t v) {
    v &= 0xF;
    return static_cast<char>(v < 10 ? '0' + v : 'A' + v - 10);
}

// Writes the n low hex digits of v into dst, upper case, most significant first.
static void proto_frame_hex_digits(char* dst, uint16_t v, uint8_t n) {
    while (n--) {
        dst[n] = proto_frame_hex_digit(v);
        v = static_cast<uint16_t>(v >> 4);
    }
}

// Value of one hex digit (either case), or -1.
static int8_t proto_frame_hex(char c) {
    if (c >= '0' && c <= '9') return static_cast<int8_t>(c - '0');
    if (c >= 'A' && c <= 'F') return static_cast<int8_t>(c - 'A' + 10);
    if (c >= 'a' && c <= 'f') return static_cast<int8_t>(c - 'a' + 10);
    return -1;
}

// The seq a reply to this line must echo.
int16_t proto_frame_seq(const char* line, size_t len) {
    if (len > 0 && line[0] != '$') {
        return PROTO_SEQ_PLAIN;
    }
    if (len < 3) {  // also nothing at all: a line lost whole
        return PROTO_SEQ_UNKNOWN;
    }
    int8_t hi = proto_frame_hex(line[1]);
    int8_t lo = proto_frame_hex(line[2]);
    if (hi < 0 || lo < 0) {
        return PROTO_SEQ_UNKNOWN;
    }
    return static_cast<int16_t>(hi * 16 + lo);
}

// Splits and checks a line.
uint8_t proto_frame_parse(const char* line, size_t len, ProtoFrame* frame) {
    frame->seq = proto_frame_seq(line, len);
    frame->payload = line;
    frame->len = len;
    frame->crc = 0;
    if (frame->seq == PROTO_SEQ_PLAIN) {
        return PROTO_FRAME_OK;
    }
    bool readable = frame->seq >= 0;
    if (len >= 3 && line[1] == '!' && line[2] == '!') {
        frame->seq = PROTO_SEQ_ASYNC;
        readable = true;
    } else if (len >= 3 && line[1] == '?' && line[2] == '?') {
        readable = true;
    }
    if (!readable || len < PROTO_FRAME_OVERHEAD || line[3] != ' ' || line[len - 5] != '*') {
        return PROTO_FRAME_BAD;
    }
    uint16_t carried = 0;
    for (size_t i = len - 4; i < len; i++) {
        int8_t d = proto_frame_hex(line[i]);
        if (d < 0) {
            return PROTO_FRAME_BAD;
        }
        carried = static_cast<uint16_t>((carried << 4) | static_cast<uint16_t>(d));
    }
    frame->payload = line + 4;
    frame->len = len - PROTO_FRAME_OVERHEAD;
    frame->crc = proto_crc16_update(PROTO_CRC16_INIT, line + 1, len - 6);
    return frame->crc == carried ? PROTO_FRAME_OK : PROTO_FRAME_BAD_CRC;
}

// Writes data to the sink, adding it to the CRC when framed.
void proto_out_mem(ProtoOut* out, const char* data, size_t len) {
    if (out->seq != PROTO_SEQ_PLAIN) {
        out->crc = proto_crc16_update(out->crc, data, len);
    }
    out->put(out->ctx, data, len);
}

void proto_out_str(ProtoOut* out, const char* text) {
    proto_out_mem(out, text, strlen(text));
}

void proto_out_char(ProtoOut* out, char c) {
    proto_out_mem(out, &c, 1);
}

void proto_out_u32(ProtoOut* out, uint32_t v) {
    char tmp[12];
    proto_out_mem(out, tmp, proto_format_u32(tmp, sizeof tmp, v));
}

// The sign, then the magnitude through proto_out_u32 (one digit writer for both).
void proto_out_i32(ProtoOut* out, int32_t v) {
    if (v < 0) {
        proto_out_char(out, '-');
    }
    proto_out_u32(out, v < 0 ? 0u - static_cast<uint32_t>(v) : static_cast<uint32_t>(v));
}

void proto_out_float(ProtoOut* out, float v, uint8_t decimals) {
    char tmp[24];
    proto_out_mem(out, tmp, proto_format_float(tmp, sizeof tmp, v, decimals));
}

void proto_out_hex16(ProtoOut* out, uint16_t v) {
    char tmp[4];
    proto_frame_hex_digits(tmp, v, 4);
    proto_out_mem(out, tmp, sizeof tmp);
}

// Copies a flash string through a small stack buffer.
void proto_out_rom(ProtoOut* out, const char* rom_text) {
    char chunk[16];
    size_t n = 0;
    for (char c = static_cast<char>(proto_rom_byte(rom_text)); c; c = static_cast<char>(proto_rom_byte(++rom_text))) {
        chunk[n++] = c;
        if (n == sizeof chunk) {
            proto_out_mem(out, chunk, n);
            n = 0;
        }
    }
    if (n) {
        proto_out_mem(out, chunk, n);
    }
}

// Starts a line: "$" then the seq digits or marker and a space, all but "$" in the CRC.
void proto_out_begin(ProtoOut* out, ProtoPutFn put, void* ctx, int16_t seq) {
    out->put = put;
    out->ctx = ctx;
    out->crc = PROTO_CRC16_INIT;
    out->seq = seq;
    if (seq == PROTO_SEQ_PLAIN) {
        return;
    }
    char dollar = '$';
    put(ctx, &dollar, 1);
    char head[3] = {'?', '?', ' '};
    if (seq == PROTO_SEQ_ASYNC) {
        head[0] = head[1] = '!';
    } else if (seq >= 0 && seq <= 255) {
        proto_frame_hex_digits(head, static_cast<uint16_t>(seq), 2);
    }
    proto_out_mem(out, head, sizeof head);
}

// Ends the line: the CRC of everything after "$", then the newline.
void proto_out_end(ProtoOut* out) {
    if (out->seq != PROTO_SEQ_PLAIN) {
        char tail[5] = {'*'};
        proto_frame_hex_digits(tail + 1, out->crc, 4);
        out->put(out->ctx, tail, sizeof tail);
    }
    char newline = '\n';
    out->put(out->ctx, &newline, 1);
}

// Appends to a ProtoBuf, or marks it overflowed.
void proto_buf_put(void* ctx, const char* data, size_t len) {
    ProtoBuf* buf = static_cast<ProtoBuf*>(ctx);
    if (buf->overflow || len > buf->cap - buf->len) {
        buf->overflow = 1;
        return;
    }
    memcpy(buf->data + buf->len, data, len);
    buf->len += len;
}

// Builds one whole line into out.
size_t proto_frame_build(char* out, size_t cap, int16_t seq, const char* payload, size_t len) {
    ProtoBuf buf = {out, cap, 0, 0};
    ProtoOut o;
    proto_out_begin(&o, proto_buf_put, &buf, seq);
    proto_out_mem(&o, payload, len);
    proto_out_end(&o);
    return buf.overflow ? 0 : buf.len;
}
