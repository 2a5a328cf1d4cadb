// Line assembler: keeps at most cap bytes of a line, reports overlong lines once, at their end, and lines that lost
// bytes before they arrived (proto_line_gap) whole, at their end.
#include "proto_line.h"

static_assert(PROTO_LINE_READY + PROTO_LINE_CUT == PROTO_LINE_TOO_LONG, "an event is READY + the overflow bits");
static_assert(PROTO_LOSS_TAIL == PROTO_LINE_GAP, "a lost head marks the next line with the loss's own bit");

// Binds the buffer and empties the assembler.
void proto_line_init(ProtoLine* line, char* buf, uint16_t cap) {
    line->buf = buf;
    line->cap = cap;
    line->len = 0;
    line->overflow = 0;
    line->done = 0;
    buf[0] = '\0';
}

// Starts the next line after an event (marked lost when the event said so). Out of line (noinline): two callers.
__attribute__((noinline)) static void proto_line_restart(ProtoLine* line) {
    if (line->done) {
        line->len = 0;
        line->overflow = line->done & PROTO_LINE_GAP;
        line->done = 0;
    }
}

// Feeds one byte: stores it, drops it (overlong line) or ends the line at CR/LF.
uint8_t proto_line_push(ProtoLine* line, uint8_t byte) {
    proto_line_restart(line);
    if (byte == '\r' || byte == '\n') {
        uint8_t overflow = line->overflow;
        if (line->len == 0 && !overflow) {
            return PROTO_LINE_NONE;
        }
        line->buf[line->len] = '\0';
        line->done = 1;
        return static_cast<uint8_t>(overflow >= PROTO_LINE_GAP ? PROTO_LINE_LOST : PROTO_LINE_READY + overflow);
    }
    if (line->overflow & PROTO_LINE_GAP) {
        return PROTO_LINE_NONE;  // a line that lost bytes keeps only what came before the loss (its seq, if framed)
    }
    if (line->len < line->cap) {
        line->buf[line->len++] = static_cast<char>(byte);
    } else {
        line->overflow |= PROTO_LINE_CUT;
    }
    return PROTO_LINE_NONE;
}

// True when the completed line starts with '$'.
bool proto_line_framed(const ProtoLine* line) {
    return line->len > 0 && line->buf[0] == '$';
}

// Ends the line in progress as lost when a line end was among the lost bytes, else marks it lost.
uint16_t proto_line_gap(ProtoLine* line, const ProtoLineLoss* loss) {
    proto_line_restart(line);
    uint8_t tail = loss->flags & PROTO_LOSS_TAIL;  // PROTO_LINE_GAP when set
    if (loss->lines_ended == 0) {
        line->overflow |= tail;
        return 0;
    }
    line->done = 1 | tail;
    return loss->lines_ended;
}
