// Host tests of firmware/lib/proto built for the logger's protocol (PROTO_SPEC_LOGGER): its WORD and UINT
// arguments and its error replies against the shared vectors (logger_vectors.h, written by tests/test_protocol.py).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <string.h>

#include <string>

#include "proto_cmd.h"
#include "proto_line.h"

struct VecLoggerRequest {
    const char* name;
    const char* bytes;
    size_t len;
    uint8_t err;
    uint8_t cmd;
    const char* word;  // NULL: none expected
    uint8_t n_uints;
    uint32_t uints[2];
    const char* reply;  // the error reply, newline included; NULL: not given
};

#include "logger_vectors.h"

// The error reply proto_out_request_error writes for a refused request, as text.
static std::string error_reply(const ProtoRequest* req, uint8_t err)
{
    static char data[PROTO_REPLY_MAX + 1];
    ProtoBuf buf = {};
    buf.data = data;
    buf.cap = sizeof data;
    ProtoOut out;
    proto_out_begin(&out, proto_buf_put, &buf, req->seq);
    proto_out_request_error(&out, req, err);
    proto_out_end(&out);
    REQUIRE(!buf.overflow);
    return std::string(data, buf.len);
}

TEST_CASE("logger requests: WORD and UINT arguments decode and are checked as the vectors say")
{
    static_assert(PROTO_USES_ARGS_WORD && PROTO_USES_ARGS_UINT, "built with the logger's protocol");
    for (const VecLoggerRequest& v : VEC_LOGGER_REQUESTS) {
        CAPTURE(v.name);
        ProtoLine line;
        char buf[PROTO_LINE_MAX + 1];
        proto_line_init(&line, buf, PROTO_LINE_MAX);
        uint8_t event = PROTO_LINE_NONE;
        for (size_t i = 0; i < v.len && event == PROTO_LINE_NONE; i++) {
            event = proto_line_push(&line, static_cast<uint8_t>(v.bytes[i]));
        }
        REQUIRE(event == PROTO_LINE_READY);
        ProtoRequest req;
        uint8_t err = proto_request_parse(&req, line.buf, line.len, false);
        CHECK(err == v.err);
        if (v.err != PROTO_ERR_OK) {
            if (v.reply) {
                CHECK(error_reply(&req, err) == v.reply);
            }
            continue;
        }
        CHECK(req.cmd == v.cmd);
        if (v.word) {
            REQUIRE(req.word != NULL);
            CHECK(strcmp(req.word, v.word) == 0);
        } else {
            CHECK(req.word == NULL);
        }
        for (uint8_t i = 0; i < 2; i++) {
            CHECK(req.uints[i] == (i < v.n_uints ? v.uints[i] : 0u));
        }
    }
}
