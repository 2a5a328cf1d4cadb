// Words and numbers: a lean decimal parser and formatter in float, the same on the host and the AVR.
#include "proto_text.h"

#include <string.h>

static const float PROTO_TEXT_FLT_MAX = 3.40282347e38f;

// Splits text at spaces in place.
uint8_t proto_tokenize(char* text, char** argv, uint8_t max) {
    uint8_t count = 0;
    char* p = text;
    while (*p) {
        while (*p == ' ') {
            *p++ = '\0';
        }
        if (!*p) {
            break;
        }
        if (count == max) {
            return static_cast<uint8_t>(max + 1);
        }
        argv[count++] = p;
        while (*p && *p != ' ') {
            p++;
        }
    }
    return count;
}

// True when all bytes are 0x20..0x7E.
bool proto_text_printable(const char* data, size_t len) {
    for (size_t i = 0; i < len; i++) {
        uint8_t c = static_cast<uint8_t>(data[i]);
        if (c < 0x20 || c > 0x7E) {
            return false;
        }
    }
    return true;
}

// Lower-cases one ASCII letter.
static char proto_text_lower(char c) {
    return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
}

// Case-insensitive word equality.
bool proto_text_equal(const char* a, const char* b) {
    while (*a && proto_text_lower(*a) == proto_text_lower(*b)) {
        a++;
        b++;
    }
    return *a == '\0' && *b == '\0';
}

// 10^n in float, exact for n <= 10 (each product is representable). Out of line (noinline): three callers.
__attribute__((noinline)) static float proto_text_pow10(uint8_t n) {
    float v = 1.0f;
    while (n--) {
        v *= 10.0f;
    }
    return v;
}

// Parses a decimal number: up to 9 significant digits kept exactly, the rest only shift the exponent.
bool proto_parse_float(const char* text, float* value) {
    const char* p = text;
    bool negative = false;
    if (*p == '+' || *p == '-') {
        negative = (*p == '-');
        p++;
    }
    uint32_t mantissa = 0;
    uint8_t kept = 0;      // significant digits held in mantissa
    int16_t exp10 = 0;     // value = mantissa * 10^exp10
    bool digits = false;   // any mantissa digit seen
    for (; *p >= '0' && *p <= '9'; p++, digits = true) {
        if (kept < 9) {
            mantissa = mantissa * 10u + static_cast<uint32_t>(*p - '0');
            kept = static_cast<uint8_t>(kept + (mantissa != 0));
        } else {
            exp10++;
        }
    }
    if (*p == '.') {
        for (p++; *p >= '0' && *p <= '9'; p++, digits = true) {
            if (kept < 9) {
                mantissa = mantissa * 10u + static_cast<uint32_t>(*p - '0');
                kept = static_cast<uint8_t>(kept + (mantissa != 0));
                exp10--;
            }
        }
    }
    if (!digits) {
        return false;
    }
    if (*p == 'e' || *p == 'E') {
        p++;
        bool exp_negative = false;
        if (*p == '+' || *p == '-') {
            exp_negative = (*p == '-');
            p++;
        }
        if (*p < '0' || *p > '9') {
            return false;
        }
        int16_t e = 0;
        for (; *p >= '0' && *p <= '9'; p++) {
            if (e < 1000) {
                e = static_cast<int16_t>(e * 10 + (*p - '0'));
            }
        }
        exp10 = static_cast<int16_t>(exp10 + (exp_negative ? -e : e));
    }
    if (*p != '\0') {
        return false;
    }
    float v = static_cast<float>(mantissa);
    if (mantissa != 0) {
        if (exp10 > 38 + 9) {
            return false;
        }
        while (exp10 > 0) {
            uint8_t step = exp10 > 10 ? 10 : static_cast<uint8_t>(exp10);
            v *= proto_text_pow10(step);
            exp10 = static_cast<int16_t>(exp10 - step);
            if (v > PROTO_TEXT_FLT_MAX) {
                return false;
            }
        }
        while (exp10 < 0 && v != 0.0f) {
            uint8_t step = exp10 < -10 ? 10 : static_cast<uint8_t>(-exp10);
            v /= proto_text_pow10(step);
            exp10 = static_cast<int16_t>(exp10 + step);
        }
    }
    *value = negative ? -v : v;
    return true;
}

// Parses a decimal integer, saturating at the int32 limits.
bool proto_parse_u32(const char* text, uint32_t* value) {
    if (*text < '0' || *text > '9') {
        return false;
    }
    uint32_t v = 0;
    for (; *text >= '0' && *text <= '9'; text++) {
        uint32_t digit = static_cast<uint32_t>(*text - '0');
        if (v > (0xFFFFFFFFu - digit) / 10u) {
            return false;  // beyond uint32
        }
        v = v * 10u + digit;
    }
    if (*text != '\0') {
        return false;
    }
    *value = v;
    return true;
}

bool proto_text_word(const char* text, size_t max_len) {
    size_t n = 0;
    for (; text[n] != '\0'; n++) {
        char c = text[n];
        bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_'
                  || c == '-';
        if (!ok || n >= max_len) {
            return false;
        }
    }
    return n > 0;
}

bool proto_text_int(const char* text) {
    if (*text == '+' || *text == '-') {
        text++;
    }
    if (*text == '\0') {
        return false;
    }
    for (; *text; text++) {
        if (*text < '0' || *text > '9') {
            return false;
        }
    }
    return true;
}

bool proto_parse_int(const char* text, int32_t* value) {
    const char* p = text;
    bool negative = false;
    if (*p == '+' || *p == '-') {
        negative = (*p == '-');
        p++;
    }
    if (*p < '0' || *p > '9') {
        return false;
    }
    uint32_t magnitude = 0;
    for (; *p >= '0' && *p <= '9'; p++) {
        // At most 0x80000000 / 10 the product cannot wrap; above it, it exceeds 2^31 anyway.
        magnitude = magnitude > 0x80000000u / 10u ? 0x80000000u : magnitude * 10u + static_cast<uint32_t>(*p - '0');
        if (magnitude > 0x80000000u) {
            magnitude = 0x80000000u;  // saturate: the range check rejects it
        }
    }
    if (*p != '\0') {
        return false;
    }
    if (negative) {
        *value = magnitude >= 0x80000000u ? INT32_MIN : -static_cast<int32_t>(magnitude);
    } else {
        *value = magnitude >= 0x80000000u ? INT32_MAX : static_cast<int32_t>(magnitude);
    }
    return true;
}

// Copies text into out if it fits with its NUL; returns its length or 0. Out of line (noinline): the formatters
// share it.
__attribute__((noinline)) static size_t proto_text_put(char* out, size_t cap, const char* text, size_t len) {
    if (len + 1 > cap) {
        return 0;
    }
    memcpy(out, text, len);
    out[len] = '\0';
    return len;
}

// Writes digits of v right-aligned ending at end (exclusive); returns the first digit's position. Out of line
// (noinline): the float and the integer formatters share it.
__attribute__((noinline)) static char* proto_text_digits(char* end, uint32_t v, uint8_t min_digits) {
    uint8_t n = 0;
    do {
        *--end = static_cast<char>('0' + v % 10u);
        v /= 10u;
        n++;
    } while (v != 0 || n < min_digits);
    return end;
}

// Formats a float with trimmed decimals: whole and fractional parts apart, so every digit is the float's own.
size_t proto_format_float(char* out, size_t cap, float v, uint8_t decimals) {
    if (v != v) {
        return proto_text_put(out, cap, "nan", 3);
    }
    // Sign and magnitude from the sign bit (no float calls; -0 has no '-' below, as its value is 0).
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    bool negative = (bits >> 31) != 0;
    bits &= 0x7FFFFFFFu;
    float magnitude;
    memcpy(&magnitude, &bits, sizeof magnitude);
    if (magnitude >= 4294967040.0f) {  // the largest float below 2^32
        return proto_text_put(out, cap, negative ? "-inf" : "inf", negative ? 4 : 3);
    }
    if (decimals > 9) {
        decimals = 9;
    }
    uint32_t whole = static_cast<uint32_t>(magnitude);
    float scale_f = proto_text_pow10(decimals);
    uint32_t scale = static_cast<uint32_t>(scale_f);
    uint32_t frac = static_cast<uint32_t>((magnitude - static_cast<float>(whole)) * scale_f + 0.5f);
    if (frac >= scale) {
        frac -= scale;
        whole++;
    }
    while (decimals > 0 && frac % 10u == 0) {
        frac /= 10u;
        decimals--;
    }
    char tmp[24];
    char* end = tmp + sizeof tmp;
    char* p = end;
    if (decimals > 0) {
        p = proto_text_digits(p, frac, decimals);
        *--p = '.';
    }
    p = proto_text_digits(p, whole, 1);
    if (negative && (whole != 0 || decimals != 0)) {
        *--p = '-';
    }
    return proto_text_put(out, cap, p, static_cast<size_t>(end - p));
}

// Formats an unsigned integer.
size_t proto_format_u32(char* out, size_t cap, uint32_t v) {
    char tmp[12];
    char* end = tmp + sizeof tmp;
    char* p = proto_text_digits(end, v, 1);
    return proto_text_put(out, cap, p, static_cast<size_t>(end - p));
}

// Formats a signed integer.
size_t proto_format_i32(char* out, size_t cap, int32_t v) {
    char tmp[12];
    char* end = tmp + sizeof tmp;
    uint32_t magnitude = v < 0 ? 0u - static_cast<uint32_t>(v) : static_cast<uint32_t>(v);
    char* p = proto_text_digits(end, magnitude, 1);
    if (v < 0) {
        *--p = '-';
    }
    return proto_text_put(out, cap, p, static_cast<size_t>(end - p));
}
