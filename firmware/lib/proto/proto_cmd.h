// Requests: decode and check a line against the board's proto_defs.h, and write the standard replies.
#ifndef PROTO_CMD_H
#define PROTO_CMD_H

#include <stddef.h>
#include <stdint.h>

#include "proto_defs.h"
#include "proto_frame.h"

#define PROTO_ARGV_MAX 4  // words kept: the command and up to 3 arguments

// A decoded request. After an error only seq (and the fields that error names) are meaningful.
struct ProtoRequest {
    int16_t seq;                  // what the reply carries: PROTO_SEQ_PLAIN, 0..255, PROTO_SEQ_UNKNOWN
    uint8_t cmd;                  // ProtoCmd, PROTO_CMD_NONE until known
    uint8_t param;                // ProtoParam named (get, set) or implied (telemetry), else PROTO_PARAM_NONE
    float value;                  // the VALUE, within the parameter's range (integral for int parameters)
#if PROTO_USES_ARGS_WORD
    const char* word;             // the WORD argument (checked: [A-Za-z0-9._-], <= PROTO_WORD_MAX), or NULL
#endif
#if PROTO_USES_ARGS_UINT
    uint32_t uints[2];            // the UINT arguments, in order (0 when left out)
#endif
    uint8_t argc;                 // words in argv, the command included
    char* argv[PROTO_ARGV_MAX];   // the words, in the line buffer
    const char* detail;           // the word an error is about, or NULL
    uint16_t crc;                 // the CRC a framed line should have carried (for BAD_CRC)
};

// Decodes one line from proto_line (NUL-terminated, len bytes, split in place) and makes every
// check that needs no drive state. overlong: the assembler said PROTO_LINE_TOO_LONG.
// Returns PROTO_ERR_OK or the error to answer; req->seq is set either way. Nothing else changes,
// so a refused request has no effect. argv and detail point into line: reply before the line
// assembler gets its next byte.
uint8_t proto_request_parse(ProtoRequest* req, char* line, size_t len, bool overlong);

// Whether a parsed request is accepted in state (ProtoState); if not, answer BAD_STATE.
bool proto_request_allowed(const ProtoRequest* req, uint8_t state);

// The name tables of proto_defs.h (they live in flash: use these, not the arrays).
enum ProtoNames {
    PROTO_NAMES_CMD = 0,
    PROTO_NAMES_ERR = 1,
    PROTO_NAMES_FAULT = 2,
    PROTO_NAMES_STATE = 3,
    PROTO_NAMES_PARAM = 4,
    PROTO_NAMES_USAGE = 5,  // each command's arguments as `usage:` shows them (PROTO_USES_USAGE_TEXT specs only)
};

// The code whose name equals word, ASCII case ignored; 0xFF (PROTO_CMD_NONE, ...) when none does.
uint8_t proto_name_find(uint8_t table, const char* word);
uint8_t proto_cmd_find(const char* name);    // proto_name_find(PROTO_NAMES_CMD, name)
uint8_t proto_param_find(const char* name);  // proto_name_find(PROTO_NAMES_PARAM, name)

// Copies a code's name into dst (PROTO_NAME_SIZE always fits); "?" for a code out of range.
// Returns the length.
size_t proto_name_copy(char* dst, size_t cap, uint8_t table, uint8_t code);

// Appends a code's name to a line ("?" when out of range).
void proto_out_name(ProtoOut* out, uint8_t table, uint8_t code);

// Copies a command's or a parameter's definition out of flash; false if the code is out of range.
bool proto_cmd_def(uint8_t cmd, ProtoCmdDef* def);
bool proto_param_def(uint8_t param, ProtoParamDef* def);

// Parses text as a value of param and checks its range: PROTO_ERR_OK, _BAD_ARG or _OUT_OF_RANGE.
uint8_t proto_param_parse(uint8_t param, const char* text, float* value);

// Reply payloads: write them between proto_out_begin(&out, put, ctx, req.seq) and proto_out_end.
void proto_out_ok(ProtoOut* out, uint8_t cmd);                    // "ok CMD"
void proto_out_param(ProtoOut* out, uint8_t param, float value);  // " name=value" (append to ok)
void proto_out_help(ProtoOut* out);                               // "ok help CMD CMD ..."
// "err NAME" and, if message is not NULL, " message" (a RAM string; for a flash one pass NULL and
// append " " and the text with PROTO_OUT_LIT).
void proto_out_error(ProtoOut* out, uint8_t err, const char* message);
// The standard "err NAME message" for an error of proto_request_parse.
void proto_out_request_error(ProtoOut* out, const ProtoRequest* req, uint8_t err);
// "err BAD_STATE CMD not allowed in STATE".
void proto_out_state_error(ProtoOut* out, const ProtoRequest* req, uint8_t state);

#endif
