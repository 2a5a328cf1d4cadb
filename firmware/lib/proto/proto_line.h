// Line assembler: bytes in one at a time, whole lines out, from a fixed caller buffer; lines that lost bytes in the
// board's receive buffer are told apart, never merged.
#ifndef PROTO_LINE_H
#define PROTO_LINE_H

#include <stddef.h>
#include <stdint.h>

// What proto_line_push reports after a byte.
enum ProtoLineEvent {
    PROTO_LINE_NONE = 0,      // nothing complete yet
    PROTO_LINE_READY = 1,     // buf holds a whole line (NUL-terminated, no CR/LF), len its length
    PROTO_LINE_TOO_LONG = 2,  // the line exceeded cap: buf holds its first cap bytes, the rest was dropped
    PROTO_LINE_LOST = 3,      // bytes of the line were lost before they reached the assembler: buf holds what came
                              // before the loss (nothing when its head was lost)
};

// '\r' and '\n' both end a line; empty lines are skipped, so "\r\n" ends one line, not two.
// After an event the line stays in buf until the next byte is pushed.
struct ProtoLine {
    char* buf;         // caller's storage of cap + 1 bytes (room for the NUL)
    uint16_t cap;      // longest line kept, in bytes, without its terminator
    uint16_t len;      // bytes in buf
    uint8_t overflow;  // PROTO_LINE_CUT while discarding the tail of an overlong line, | PROTO_LINE_GAP once bytes of
                       // the line were lost before they came (proto_line_gap)
    uint8_t done;      // set right after an event: the next byte starts a new line (| PROTO_LINE_GAP: one that lost
                       // its first bytes)
};
#define PROTO_LINE_CUT 1
#define PROTO_LINE_GAP 2

// Binds the buffer (cap + 1 bytes) and empties the assembler.
void proto_line_init(ProtoLine* line, char* buf, uint16_t cap);

// Feeds one byte; returns a ProtoLineEvent.
uint8_t proto_line_push(ProtoLine* line, uint8_t byte);

// True when the completed line is framed (starts with '$').
bool proto_line_framed(const ProtoLine* line);

// What a receive buffer lost between the bytes it kept, counted as bytes arrive (in the receive interrupt, with
// proto_line_loss_arrive) and handed to proto_line_gap. Zero-initialised it means "nothing lost".
struct ProtoLineLoss {
    uint16_t lines_ended;  // lines that ended among the lost bytes (their CR/LF was lost; runs of CR/LF count once)
    uint8_t flags;         // PROTO_LOSS_*
};
#define PROTO_LOSS_LOST 1       // bytes were lost since the last proto_line_loss_take
#define PROTO_LOSS_TAIL 2       // a byte other than CR/LF was lost after the last of those line ends
#define PROTO_LOSS_AFTER_END 4  // the last byte that arrived, kept or lost, was CR or LF

// One byte arrived; room: the buffer has space for it. Returns whether to keep it: once a byte is lost none is kept
// until the loss is taken (so every kept byte lies before the loss or after it, never between two of its bytes), and
// each lost byte is counted. Small: it runs in the receive interrupt.
static inline bool proto_line_loss_arrive(ProtoLineLoss* loss, uint8_t byte, bool room)
{
    uint8_t flags = loss->flags;
    uint8_t end = (byte == '\r' || byte == '\n') ? PROTO_LOSS_AFTER_END : 0;
    bool keep = room && !(flags & PROTO_LOSS_LOST);
    if (!keep) {
        if (!end) {
            flags |= PROTO_LOSS_LOST | PROTO_LOSS_TAIL;
        } else {
            if (!(flags & PROTO_LOSS_AFTER_END)) loss->lines_ended++;
            flags = (uint8_t)((flags | PROTO_LOSS_LOST) & ~PROTO_LOSS_TAIL);
        }
    }
    loss->flags = (uint8_t)((flags & ~PROTO_LOSS_AFTER_END) | end);
    return keep;
}

// Moves the loss counted so far into *taken and clears it (the stream position, PROTO_LOSS_AFTER_END, stays). Call
// with the receive interrupt held off, and only when every kept byte has been pushed: the loss lies after all of them.
static inline void proto_line_loss_take(ProtoLineLoss* loss, ProtoLineLoss* taken)
{
    *taken = *loss;
    loss->lines_ended = 0;
    loss->flags &= PROTO_LOSS_AFTER_END;
}

// Bytes were lost right after the last byte pushed (loss: as taken). Returns how many lines ended lost there, each to
// be answered as a PROTO_LINE_LOST event: the first is the line in progress (buf holds the len bytes that came, not
// NUL-terminated; len may be 0), the others were lost whole. The line after them starts marked lost when PROTO_LOSS_TAIL says its head was lost.
uint16_t proto_line_gap(ProtoLine* line, const ProtoLineLoss* loss);

#endif
