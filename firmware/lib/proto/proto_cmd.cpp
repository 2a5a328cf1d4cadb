// Requests against the generated tables, which this file defines (PROTO_DEFS_IMPL), in flash.
#define PROTO_DEFS_IMPL
#include "proto_cmd.h"

#include <string.h>

#include "proto_text.h"

#define PROTO_CMD_STR_(x) #x
#define PROTO_CMD_STR(x) PROTO_CMD_STR_(x)  // a number macro's digits as a string literal

// A packed name table (names in code order, each ended by a NUL) and its name count; NULL, 0 when unknown.
static const char* proto_names(uint8_t table, uint8_t* rows) {
    switch (table) {
        case PROTO_NAMES_CMD: *rows = PROTO_CMD_COUNT; return PROTO_CMD_NAMES;
        case PROTO_NAMES_ERR: *rows = PROTO_ERR_COUNT; return PROTO_ERR_NAMES;
        case PROTO_NAMES_FAULT: *rows = PROTO_FAULT_COUNT; return PROTO_FAULT_NAMES;
        case PROTO_NAMES_STATE: *rows = PROTO_STATE_COUNT; return PROTO_STATE_NAMES;
        case PROTO_NAMES_PARAM: *rows = PROTO_PARAM_COUNT; return PROTO_PARAM_NAMES;
#ifdef PROTO_USES_USAGE_TEXT
        case PROTO_NAMES_USAGE: *rows = PROTO_CMD_COUNT; return PROTO_CMD_USAGE;
#endif
        default: *rows = 0; return NULL;
    }
}

// The name after the one at rom (past its NUL). Out of line (noinline): two callers.
__attribute__((noinline)) static const char* proto_name_next(const char* rom) {
    while (proto_rom_byte(rom++) != '\0') {
    }
    return rom;
}

// Lower-cases one ASCII letter.
static char proto_cmd_lower(char c) {
    return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
}

// Case-insensitive equality of a RAM word and a flash name.
static bool proto_cmd_rom_equal(const char* word, const char* rom) {
    for (;; word++, rom++) {
        char c = static_cast<char>(proto_rom_byte(rom));
        if (proto_cmd_lower(*word) != proto_cmd_lower(c)) return false;
        if (c == '\0') return true;
    }
}

uint8_t proto_name_find(uint8_t table, const char* word) {
    uint8_t rows;
    const char* row = proto_names(table, &rows);
    for (uint8_t i = 0; i < rows; i++, row = proto_name_next(row)) {
        if (proto_cmd_rom_equal(word, row)) return i;
    }
    return 0xFF;
}

uint8_t proto_cmd_find(const char* name) { return proto_name_find(PROTO_NAMES_CMD, name); }
uint8_t proto_param_find(const char* name) { return proto_name_find(PROTO_NAMES_PARAM, name); }

// The flash address of a name, or NULL.
static const char* proto_name_row(uint8_t table, uint8_t code) {
    uint8_t rows;
    const char* name = proto_names(table, &rows);
    if (code >= rows) return NULL;
    while (code--) name = proto_name_next(name);
    return name;
}

size_t proto_name_copy(char* dst, size_t cap, uint8_t table, uint8_t code) {
    const char* row = proto_name_row(table, code);
    size_t n = 0;
    if (cap == 0) return 0;
    if (row == NULL) {
        row = "?";
        while (row[n] && n + 1 < cap) dst[n] = row[n], n++;
    } else {
        for (char c; n + 1 < cap && (c = static_cast<char>(proto_rom_byte(row + n))) != '\0'; n++) dst[n] = c;
    }
    dst[n] = '\0';
    return n;
}

void proto_out_name(ProtoOut* out, uint8_t table, uint8_t code) {
    const char* row = proto_name_row(table, code);
    if (row) {
        proto_out_rom(out, row);
    } else {
        proto_out_char(out, '?');
    }
}

bool proto_cmd_def(uint8_t cmd, ProtoCmdDef* def) {
    if (cmd >= PROTO_CMD_COUNT) return false;
    proto_rom_read(def, &PROTO_CMDS[cmd], sizeof *def);
    return true;
}

bool proto_param_def(uint8_t param, ProtoParamDef* def) {
    if (param >= PROTO_PARAM_COUNT) return false;
    proto_rom_read(def, &PROTO_PARAMS[param], sizeof *def);
    return true;
}

// How many arguments each ProtoArgs shape has.
static uint8_t proto_cmd_arg_count(uint8_t shape) {
#if PROTO_USES_ARGS_UINT
    if (shape == PROTO_ARGS_WORD_UINT_UINT) return 3;
#endif
    return shape == PROTO_ARGS_NAME_VALUE ? 2 : (shape == PROTO_ARGS_NONE ? 0 : 1);
}

// Whether a parameter is an int parameter.
static bool proto_cmd_param_is_int(uint8_t param) {
    ProtoParamDef def;
    return proto_param_def(param, &def) && def.type == PROTO_TYPE_INT;
}

// Parses and range-checks a parameter value.
uint8_t proto_param_parse(uint8_t param, const char* text, float* value) {
    ProtoParamDef def;
    if (!proto_param_def(param, &def)) return PROTO_ERR_UNKNOWN_PARAM;
    // An int parameter's VALUE is [+-]digits, read by the float parser: exact, as the spec keeps int ranges within
    // +-2^24. Digits beyond every float are out of every range.
    float v;
    bool is_int = def.type == PROTO_TYPE_INT;
    if (is_int && !proto_text_int(text)) return PROTO_ERR_BAD_ARG;
    if (!proto_parse_float(text, &v)) return is_int ? PROTO_ERR_OUT_OF_RANGE : PROTO_ERR_BAD_ARG;
    if (v < def.min || v > def.max) return PROTO_ERR_OUT_OF_RANGE;
    *value = v;
    return PROTO_ERR_OK;
}

// Frame check, words, command, argument count, parameter name, value: the first failure wins.
uint8_t proto_request_parse(ProtoRequest* req, char* line, size_t len, bool overlong) {
    req->seq = proto_frame_seq(line, len);
    req->cmd = PROTO_CMD_NONE;
    req->param = PROTO_PARAM_NONE;
    req->value = 0.0f;
#if PROTO_USES_ARGS_WORD
    req->word = NULL;
#endif
#if PROTO_USES_ARGS_UINT
    req->uints[0] = req->uints[1] = 0;
#endif
    req->argc = 0;
    req->detail = NULL;
    req->crc = 0;
    if (overlong) return PROTO_ERR_TOO_LONG;
    if (!proto_text_printable(line, len)) return PROTO_ERR_BAD_CHAR;
    char* text = line;
    if (req->seq != PROTO_SEQ_PLAIN) {
        if (req->seq == PROTO_SEQ_UNKNOWN) return PROTO_ERR_BAD_FRAME;
        ProtoFrame frame;
        uint8_t result = proto_frame_parse(line, len, &frame);
        req->crc = frame.crc;
        if (result == PROTO_FRAME_BAD) return PROTO_ERR_BAD_FRAME;
        if (result == PROTO_FRAME_BAD_CRC) return PROTO_ERR_BAD_CRC;
        text = line + 4;
        line[len - 5] = '\0';  // the '*': ends the payload
    }
    req->argc = proto_tokenize(text, req->argv, PROTO_ARGV_MAX);
    if (req->argc == 0) {
        req->detail = text;  // empty
        return PROTO_ERR_UNKNOWN_COMMAND;
    }
    uint8_t cmd = proto_cmd_find(req->argv[0]);
    if (cmd == PROTO_CMD_NONE) {
        req->detail = req->argv[0];
        return PROTO_ERR_UNKNOWN_COMMAND;
    }
    req->cmd = cmd;
    ProtoCmdDef def;
    proto_cmd_def(cmd, &def);
    uint8_t most = proto_cmd_arg_count(def.args);
    uint8_t given = static_cast<uint8_t>(req->argc - 1);
    if (req->argc > PROTO_ARGV_MAX || given > most || given + def.optional < most) return PROTO_ERR_BAD_ARG;
    req->param = def.param;
    uint8_t next = 1;
    if ((def.args == PROTO_ARGS_NAME || def.args == PROTO_ARGS_NAME_VALUE) && given >= 1) {
        req->param = proto_param_find(req->argv[1]);
        if (req->param == PROTO_PARAM_NONE) {
            req->detail = req->argv[1];
            return PROTO_ERR_UNKNOWN_PARAM;
        }
        next = 2;
    }
    if (def.args == PROTO_ARGS_NAME_VALUE || def.args == PROTO_ARGS_VALUE) {
        uint8_t err = proto_param_parse(req->param, req->argv[next], &req->value);
        if (err != PROTO_ERR_OK) {
            req->detail = req->argv[next];
            return err;
        }
    }
#if PROTO_USES_ARGS_WORD
    if ((def.args == PROTO_ARGS_WORD || def.args == PROTO_ARGS_WORD_UINT_UINT) && given >= 1) {
        if (!proto_text_word(req->argv[1], PROTO_WORD_MAX)) {
            req->detail = req->argv[1];
            return PROTO_ERR_BAD_ARG;
        }
        req->word = req->argv[1];
        next = 2;
    }
#endif
#if PROTO_USES_ARGS_UINT
    if (def.args == PROTO_ARGS_UINT || def.args == PROTO_ARGS_WORD_UINT_UINT) {
        for (uint8_t i = 0; next < req->argc && i < 2; i++, next++) {
            if (!proto_parse_u32(req->argv[next], &req->uints[i])) {
                req->detail = req->argv[next];
                return PROTO_ERR_BAD_ARG;
            }
        }
    }
#endif
    return PROTO_ERR_OK;
}

// State mask of the command, widened to every state for a live parameter's VALUE.
bool proto_request_allowed(const ProtoRequest* req, uint8_t state) {
    ProtoCmdDef def;
    if (!proto_cmd_def(req->cmd, &def) || state >= PROTO_STATE_COUNT) return false;
    if (def.states & (1u << state)) return true;
    ProtoParamDef param;
    bool takes_value = def.args == PROTO_ARGS_NAME_VALUE || def.args == PROTO_ARGS_VALUE;
    return takes_value && proto_param_def(req->param, &param) && (param.flags & PROTO_PARAM_LIVE);
}

void proto_out_ok(ProtoOut* out, uint8_t cmd) {
    PROTO_OUT_LIT(out, "ok ");
    proto_out_name(out, PROTO_NAMES_CMD, cmd);
}

// " name=value": integers for int parameters, else PROTO_FLOAT_DECIMALS decimals trimmed.
void proto_out_param(ProtoOut* out, uint8_t param, float value) {
    proto_out_char(out, ' ');
    proto_out_name(out, PROTO_NAMES_PARAM, param);
    proto_out_char(out, '=');
    if (proto_cmd_param_is_int(param)) {
        proto_out_i32(out, static_cast<int32_t>(value < 0.0f ? value - 0.5f : value + 0.5f));
    } else {
        proto_out_float(out, value, PROTO_FLOAT_DECIMALS);
    }
}

void proto_out_help(ProtoOut* out) {
    proto_out_ok(out, PROTO_CMD_HELP);
    for (uint8_t i = 0; i < PROTO_CMD_COUNT; i++) {
        proto_out_char(out, ' ');
        proto_out_name(out, PROTO_NAMES_CMD, i);
    }
}

void proto_out_error(ProtoOut* out, uint8_t err, const char* message) {
    PROTO_OUT_LIT(out, "err ");
    proto_out_name(out, PROTO_NAMES_ERR, err);
    if (message) {
        proto_out_char(out, ' ');
        proto_out_str(out, message);
    }
}

// Writes 'word' in quotes.
static void proto_out_quoted(ProtoOut* out, const char* word) {
    proto_out_char(out, '\'');
    proto_out_str(out, word ? word : "");
    proto_out_char(out, '\'');
}

// "usage: set NAME VALUE", "usage: get [NAME]": the spec's usage text, or else each argument's kind.
static void proto_out_usage(ProtoOut* out, uint8_t cmd) {
    PROTO_OUT_LIT(out, "usage: ");
    proto_out_name(out, PROTO_NAMES_CMD, cmd);
#ifdef PROTO_USES_USAGE_TEXT
    const char* text = proto_name_row(PROTO_NAMES_USAGE, cmd);
    if (text != NULL && proto_rom_byte(text) != '\0') {
        proto_out_char(out, ' ');
        proto_out_rom(out, text);
    }
#else
    ProtoCmdDef def;
    proto_cmd_def(cmd, &def);
    uint8_t count = proto_cmd_arg_count(def.args);
    for (uint8_t i = 0; i < count; i++) {
        bool optional = i + def.optional >= count;
        bool is_name = def.args != PROTO_ARGS_VALUE && i == 0;
        PROTO_OUT_LIT(out, " ");
        if (optional) proto_out_char(out, '[');
        if (is_name) {
            PROTO_OUT_LIT(out, "NAME");
        } else {
            PROTO_OUT_LIT(out, "VALUE");
        }
        if (optional) proto_out_char(out, ']');
    }
#endif
}

#if PROTO_USES_ARGS_WORD || PROTO_USES_ARGS_UINT
// What kind of argument a refused word (req->detail) is: PROTO_ARGS_WORD, _UINT, or _VALUE for a parameter's number.
static uint8_t proto_cmd_detail_kind(const ProtoRequest* req) {
    ProtoCmdDef def;
    if (!proto_cmd_def(req->cmd, &def)) return PROTO_ARGS_VALUE;
    switch (def.args) {
        case PROTO_ARGS_WORD: return PROTO_ARGS_WORD;
        case PROTO_ARGS_UINT: return PROTO_ARGS_UINT;
        case PROTO_ARGS_WORD_UINT_UINT:
            return (req->argc >= 2 && req->detail == req->argv[1]) ? PROTO_ARGS_WORD : PROTO_ARGS_UINT;
        default: return PROTO_ARGS_VALUE;
    }
}
#else
#define proto_cmd_detail_kind(req) PROTO_ARGS_VALUE  // only parameters' numbers are refused words
#endif

// The standard message of each request error.
void proto_out_request_error(ProtoOut* out, const ProtoRequest* req, uint8_t err) {
    proto_out_error(out, err, NULL);
    proto_out_char(out, ' ');
    switch (err) {
        case PROTO_ERR_BAD_CHAR:
            PROTO_OUT_LIT(out, "non-printable byte");
            break;
        case PROTO_ERR_BAD_FRAME:
            PROTO_OUT_LIT(out, "want $SS text*CCCC");
            break;
        case PROTO_ERR_BAD_CRC:
            PROTO_OUT_LIT(out, "want ");
            proto_out_hex16(out, req->crc);
            break;
        case PROTO_ERR_TOO_LONG:
            PROTO_OUT_LIT(out, "max " PROTO_CMD_STR(PROTO_LINE_MAX) " bytes");
            break;
#ifdef PROTO_RX_WINDOW  // a protocol with a receive window answers lines that overran it with OVERRUN
        case PROTO_ERR_OVERRUN:
            PROTO_OUT_LIT(out, "bytes lost");
            break;
#endif
        case PROTO_ERR_UNKNOWN_COMMAND:
            proto_out_quoted(out, req->detail);
            PROTO_OUT_LIT(out, " (try help)");
            break;
        case PROTO_ERR_BAD_ARG:
            if (req->detail == NULL) {
                proto_out_usage(out, req->cmd);
            } else {
                proto_out_quoted(out, req->detail);
                uint8_t kind = proto_cmd_detail_kind(req);
                if (kind == PROTO_ARGS_WORD) {
                    PROTO_OUT_LIT(out, " is not a name (1..");
                    proto_out_u32(out, PROTO_WORD_MAX);
                    PROTO_OUT_LIT(out, " of A-Z a-z 0-9 . _ -)");
                } else if (kind == PROTO_ARGS_UINT) {
                    PROTO_OUT_LIT(out, " is not a whole number 0..4294967295");
                } else if (proto_cmd_param_is_int(req->param)) {
                    PROTO_OUT_LIT(out, " is not an integer");
                } else {
                    PROTO_OUT_LIT(out, " is not a number");
                }
            }
            break;
        case PROTO_ERR_UNKNOWN_PARAM:
            proto_out_quoted(out, req->detail);
            PROTO_OUT_LIT(out, " (try get)");
            break;
        case PROTO_ERR_OUT_OF_RANGE: {
            ProtoParamDef def;
            if (proto_param_def(req->param, &def)) {
                proto_out_name(out, PROTO_NAMES_PARAM, req->param);
                proto_out_char(out, ' ');
                proto_out_float(out, def.min, PROTO_FLOAT_DECIMALS);
                PROTO_OUT_LIT(out, "..");
                proto_out_float(out, def.max, PROTO_FLOAT_DECIMALS);
            }
            break;
        }
        default:
            PROTO_OUT_LIT(out, "refused");
            break;
    }
}

void proto_out_state_error(ProtoOut* out, const ProtoRequest* req, uint8_t state) {
    proto_out_error(out, PROTO_ERR_BAD_STATE, NULL);
    proto_out_char(out, ' ');
    proto_out_name(out, PROTO_NAMES_CMD, req->cmd);
    PROTO_OUT_LIT(out, " not allowed in ");
    proto_out_name(out, PROTO_NAMES_STATE, state);
}
