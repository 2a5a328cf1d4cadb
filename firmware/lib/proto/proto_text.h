// Text fields of the protocol: words, numbers in and out, printable checks. No sscanf, no strtod.
#ifndef PROTO_TEXT_H
#define PROTO_TEXT_H

#include <stddef.h>
#include <stdint.h>

// Splits text in place at spaces (runs of spaces count as one) into at most max words.
// Returns the word count, or max + 1 when there are more words than max (argv holds the first max).
uint8_t proto_tokenize(char* text, char** argv, uint8_t max);

// True when every byte of data is printable ASCII (0x20..0x7E).
bool proto_text_printable(const char* data, size_t len);

// ASCII case-insensitive equality of two NUL-terminated words.
bool proto_text_equal(const char* a, const char* b);

// Parses [+-]digits[.digits][e[+-]digits] (".5" and "5." too) into a finite float.
// Returns false on anything else, including a magnitude beyond float.
bool proto_parse_float(const char* text, float* value);

// Parses [+-]digits into an int32; magnitudes beyond int32 saturate (a range check rejects them).
bool proto_parse_int(const char* text, int32_t* value);

// True when text is [+-]digits (an int parameter's VALUE; proto_param_parse reads it with proto_parse_float).
bool proto_text_int(const char* text);

// Parses digits (no sign) into a uint32; false on anything else or a value beyond 4294967295.
bool proto_parse_u32(const char* text, uint32_t* value);

// True for a name of 1..max_len bytes of A-Z a-z 0-9 . _ - (a WORD argument: a trial id, a file name).
bool proto_text_word(const char* text, size_t max_len);

// Writes v with at most `decimals` decimals (<= 9), trailing zeros and a bare '.' removed:
// 25 -> "25", 0.25 -> "0.25", -1.5 -> "-1.5", rounded half up in magnitude. NaN is "nan";
// |v| >= 4294967040 (2^32 less one float step) is "inf"/"-inf". NUL-terminates; returns the
// length, or 0 if it does not fit in cap bytes (cap >= 22 always fits).
size_t proto_format_float(char* out, size_t cap, float v, uint8_t decimals);

// Writes v in decimal, NUL-terminated; returns the length (0 if cap < 12 and it does not fit).
size_t proto_format_i32(char* out, size_t cap, int32_t v);
size_t proto_format_u32(char* out, size_t cap, uint32_t v);

#endif
