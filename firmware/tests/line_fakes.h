// Host test helpers for both boards' serial link: a request framed as the host frames it, and a line the board sent
// split into its seq, its words and its key=value fields.
#ifndef LINE_FAKES_H
#define LINE_FAKES_H

#include <stdint.h>
#include <stdlib.h>

#include <map>
#include <string>
#include <vector>

#include "proto_frame.h"

// One reply or message line, split: its seq (PROTO_SEQ_PLAIN, PROTO_SEQ_ASYNC or 0..255), its words and its
// key=value fields.
struct FakeLine {
    int seq = PROTO_SEQ_PLAIN;
    bool frame_ok = false;  // a plain line, or a framed one whose CRC is right
    std::string text;
    std::vector<std::string> words;
    std::map<std::string, std::string> fields;
    bool ok() const { return !words.empty() && words[0] == "ok"; }
    bool err(const char* name) const { return words.size() >= 2 && words[0] == "err" && words[1] == name; }
    uint32_t num(const char* key) const { return (uint32_t)strtoul(fields.at(key).c_str(), nullptr, 10); }
    double real(const char* key) const { return strtod(fields.at(key).c_str(), nullptr); }
};

// Splits "$SS text*CCCC" (the CRC checked) or a plain line (no newline).
static inline FakeLine fake_line(const std::string& raw)
{
    FakeLine l;
    ProtoFrame frame;
    l.frame_ok = proto_frame_parse(raw.data(), raw.size(), &frame) == PROTO_FRAME_OK;
    l.seq = frame.seq;
    std::string text = l.frame_ok ? std::string(frame.payload, frame.len) : raw;
    l.text = text;
    size_t i = 0;
    while (i < text.size()) {
        size_t j = text.find(' ', i);
        std::string w = text.substr(i, j == std::string::npos ? std::string::npos : j - i);
        if (!w.empty()) {
            l.words.push_back(w);
            size_t eq = w.find('=');
            if (eq != std::string::npos) {
                l.fields[w.substr(0, eq)] = w.substr(eq + 1);
            }
        }
        if (j == std::string::npos) {
            break;
        }
        i = j + 1;
    }
    return l;
}

// The framed request "$SS text*CCCC\n" the host sends with seq 0..255.
static inline std::string fake_request(int seq, const std::string& text)
{
    char line[512];
    size_t n = proto_frame_build(line, sizeof(line), (int16_t)seq, text.data(), text.size());
    return std::string(line, n);
}

#endif
