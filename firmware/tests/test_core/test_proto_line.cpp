// Host tests for proto_line's handling of a receive buffer that overflows: what the receive interrupt counts
// (proto_line_loss_arrive), what the line assembler makes of it (proto_line_gap), and a whole receiver end to end:
// every line the sender wrote gets exactly one event, whole and unchanged, or lost, never merged with another.
#include <doctest/doctest.h>
#include <string.h>

#include <string>
#include <vector>

#include "proto_line.h"

// One event of the assembler: what ended the line and what it holds.
struct LineEvent {
    uint8_t event;
    std::string text;
};

// A receiver as the RedBoard has one: a ring of RING bytes filled by the "interrupt" (arrive) and read by the "loop"
// (read_one), which hands the loss to the assembler once the ring is read empty.
template <size_t RING>
struct Receiver {
    uint8_t ring[RING];
    size_t head = 0, tail = 0;
    ProtoLineLoss loss = {0, 0};
    char buf[65];
    ProtoLine line;
    std::vector<LineEvent> events;

    Receiver() { proto_line_init(&line, buf, 64); }

    void arrive(uint8_t byte)
    {
        size_t next = (head + 1) % RING;
        if (proto_line_loss_arrive(&loss, byte, next != tail)) {
            ring[head] = byte;
            head = next;
        }
    }

    // The loop's turn: one byte into the assembler, or the loss once every kept byte is in.
    void read_one()
    {
        if (head != tail) {
            uint8_t event = proto_line_push(&line, ring[tail]);
            tail = (tail + 1) % RING;
            if (event != PROTO_LINE_NONE) events.push_back({event, std::string(line.buf, line.len)});
        } else if (loss.flags & PROTO_LOSS_LOST) {
            ProtoLineLoss taken;
            proto_line_loss_take(&loss, &taken);
            for (uint16_t n = proto_line_gap(&line, &taken); n > 0; n--) {
                events.push_back({PROTO_LINE_LOST, std::string(line.buf, line.len)});
                line.len = 0;  // the lines after the first were lost whole
            }
        }
    }

    void drain()
    {
        while (head != tail || (loss.flags & PROTO_LOSS_LOST)) read_one();
    }
};

// The non-empty lines of a stream, split at CR and LF as the assembler does.
static std::vector<std::string> lines_of(const std::string& stream)
{
    std::vector<std::string> lines;
    std::string current;
    for (char c : stream) {
        if (c == '\r' || c == '\n') {
            if (!current.empty()) lines.push_back(current);
            current.clear();
        } else {
            current += c;
        }
    }
    return lines;
}

// Checks one event per line, in order: READY holds the line itself; LOST holds a start of it (or nothing).
static size_t check_events(const std::vector<LineEvent>& events, const std::vector<std::string>& lines)
{
    REQUIRE(events.size() == lines.size());
    size_t lost = 0;
    for (size_t i = 0; i < lines.size(); i++) {
        CAPTURE(i);
        CAPTURE(lines[i]);
        CAPTURE(events[i].text);
        if (events[i].event == PROTO_LINE_READY) {
            CHECK(events[i].text == lines[i]);
        } else {
            REQUIRE(events[i].event == PROTO_LINE_LOST);
            CHECK(lines[i].compare(0, events[i].text.size(), events[i].text) == 0);
            lost++;
        }
    }
    return lost;
}

TEST_CASE("proto_line_loss_arrive: keeps bytes while there is room and nothing is lost")
{
    ProtoLineLoss loss = {0, 0};
    CHECK(proto_line_loss_arrive(&loss, 's', true));
    CHECK(proto_line_loss_arrive(&loss, '\n', true));
    CHECK(loss.lines_ended == 0);
    CHECK((loss.flags & PROTO_LOSS_LOST) == 0);
}

TEST_CASE("proto_line_loss_arrive: counts the line ends among lost bytes, a CR LF run once, and keeps nothing after")
{
    ProtoLineLoss loss = {0, 0};
    proto_line_loss_arrive(&loss, 'x', true);         // kept: a line is in progress
    CHECK_FALSE(proto_line_loss_arrive(&loss, 'y', false));  // full: lost
    CHECK_FALSE(proto_line_loss_arrive(&loss, '\r', true));  // room again, but the loss is not taken yet
    CHECK_FALSE(proto_line_loss_arrive(&loss, '\n', true));
    CHECK(loss.lines_ended == 1);
    CHECK((loss.flags & PROTO_LOSS_TAIL) == 0);  // the loss ended at a line end
    CHECK_FALSE(proto_line_loss_arrive(&loss, 'a', true));
    CHECK_FALSE(proto_line_loss_arrive(&loss, '\n', true));
    CHECK_FALSE(proto_line_loss_arrive(&loss, 'b', true));
    CHECK(loss.lines_ended == 2);
    CHECK((loss.flags & PROTO_LOSS_TAIL) != 0);  // 'b' began the next line
    ProtoLineLoss taken;
    proto_line_loss_take(&loss, &taken);
    CHECK(taken.lines_ended == 2);
    CHECK(loss.lines_ended == 0);
    CHECK(proto_line_loss_arrive(&loss, 'c', true));  // taken: bytes are kept again
}

TEST_CASE("proto_line_loss_arrive: a lost LF after a kept CR ends no line")
{
    ProtoLineLoss loss = {0, 0};
    proto_line_loss_arrive(&loss, 'x', true);
    proto_line_loss_arrive(&loss, '\r', true);
    CHECK_FALSE(proto_line_loss_arrive(&loss, '\n', false));
    CHECK(loss.lines_ended == 0);
    CHECK((loss.flags & PROTO_LOSS_TAIL) == 0);
}

TEST_CASE("proto_line_gap: a line that lost its middle ends lost, with the part that came before")
{
    char buf[65];
    ProtoLine line;
    proto_line_init(&line, buf, 64);
    for (const char* p = "$2A set amp"; *p; p++) CHECK(proto_line_push(&line, (uint8_t)*p) == PROTO_LINE_NONE);
    ProtoLineLoss loss = {0, PROTO_LOSS_LOST | PROTO_LOSS_TAIL};  // "_deg 1" lost, no line end among it
    CHECK(proto_line_gap(&line, &loss) == 0);
    for (const char* p = "0*1234"; *p; p++) proto_line_push(&line, (uint8_t)*p);
    CHECK(proto_line_push(&line, '\n') == PROTO_LINE_LOST);
    CHECK(std::string(line.buf, line.len) == "$2A set amp");  // its seq is still readable; the rest is not kept
    CHECK(proto_line_push(&line, 's') == PROTO_LINE_NONE);  // the next line is whole again
    for (const char* p = "tatus"; *p; p++) proto_line_push(&line, (uint8_t)*p);
    CHECK(proto_line_push(&line, '\n') == PROTO_LINE_READY);
    CHECK(std::string(line.buf, line.len) == "status");
}

TEST_CASE("proto_line_gap: line ends among the lost bytes end as many lines, and the next one starts lost")
{
    char buf[65];
    ProtoLine line;
    proto_line_init(&line, buf, 64);
    for (const char* p = "get"; *p; p++) proto_line_push(&line, (uint8_t)*p);
    ProtoLineLoss loss = {3, PROTO_LOSS_LOST | PROTO_LOSS_TAIL};
    CHECK(proto_line_gap(&line, &loss) == 3);
    CHECK(std::string(line.buf, line.len) == "get");
    for (const char* p = "us"; *p; p++) CHECK(proto_line_push(&line, (uint8_t)*p) == PROTO_LINE_NONE);
    CHECK(proto_line_push(&line, '\n') == PROTO_LINE_LOST);
    CHECK(line.len == 0);  // its head was lost: nothing of it is kept, so no seq is read from a tail
    CHECK(proto_line_push(&line, '\n') == PROTO_LINE_NONE);  // an empty line after it is still skipped
}

TEST_CASE("proto_line_gap: a loss that ended at a line end leaves the next line whole")
{
    char buf[65];
    ProtoLine line;
    proto_line_init(&line, buf, 64);
    proto_line_push(&line, 'x');
    ProtoLineLoss loss = {1, PROTO_LOSS_LOST};
    CHECK(proto_line_gap(&line, &loss) == 1);
    proto_line_push(&line, 'i');
    proto_line_push(&line, 'd');
    CHECK(proto_line_push(&line, '\n') == PROTO_LINE_READY);
    CHECK(std::string(line.buf, line.len) == "id");
}

TEST_CASE("receiver: without overflow every line comes whole")
{
    Receiver<16> rx;
    std::string stream = "status\nset amp_deg 12.5\r\n$07 get*ABCD\rid\n";
    for (char c : stream) {
        rx.arrive((uint8_t)c);
        rx.read_one();
    }
    rx.drain();
    CHECK(check_events(rx.events, lines_of(stream)) == 0);
}

TEST_CASE("receiver: a burst into a small ring read slowly: one event per line, none merged")
{
    // Lines of different lengths and endings (LF, CR LF, CR), read at one byte per four arrivals on average.
    std::string stream;
    const char* endings[] = {"\n", "\r\n", "\r"};
    for (int i = 0; i < 400; i++) {
        stream += (i % 3 == 0) ? "status" : (i % 3 == 1) ? "set amp_deg " + std::to_string(i % 38) : "$1F get kp*0000";
        stream += endings[i % 3];
    }
    Receiver<16> rx;
    uint32_t lcg = 12345;
    for (char c : stream) {
        rx.arrive((uint8_t)c);
        lcg = lcg * 1103515245u + 12345u;
        if ((lcg >> 16) % 4 == 0) rx.read_one();  // the loop is busy three times in four
    }
    rx.drain();
    std::vector<std::string> lines = lines_of(stream);
    size_t lost = check_events(rx.events, lines);
    CHECK(lost > 0);               // the ring did overflow
    CHECK(lost < lines.size());    // and lines got through whole
}

TEST_CASE("receiver: a line longer than the assembler keeps and loses as before")
{
    Receiver<128> rx;
    std::string stream = std::string(80, 'x') + "\nstatus\n";
    for (char c : stream) {
        rx.arrive((uint8_t)c);
        rx.read_one();
    }
    rx.drain();
    REQUIRE(rx.events.size() == 2);
    CHECK(rx.events[0].event == PROTO_LINE_TOO_LONG);
    CHECK(rx.events[1].event == PROTO_LINE_READY);
}
