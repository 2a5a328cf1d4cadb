// Host test helpers for logger_app: the board's ports as fakes, a fake SD card with a FAT32 volume, fake sensors,
// and a harness that plays the board (ticks read through the plan the app asked for) and the host (requests).
#ifndef LOGGER_FAKES_H
#define LOGGER_FAKES_H

#include <stdint.h>
#include <string.h>

#include <deque>
#include <string>
#include <vector>

#include "../line_fakes.h"
#include "../test_sensors/sensor_fakes.h"
#include "../test_storage/storage_fakes.h"
#include "logfmt_block.h"
#include "logfmt_crc32.h"
#include "logger_app.h"
#include "proto_crc16.h"

// A write to the fake link not sent yet: text (copied, as the board copies it) or a bulk run (by pointer).
struct FakeTx {
    const uint8_t* data;
    size_t len;
    std::string text;
};

// What the fake ports saw and hold; one instance, defined by the test file that defines the ports.
struct FakePorts {
    std::string out;                 // every byte the link has sent
    std::deque<FakeTx> tx;           // what waits for the link, in order
    size_t uart_step = SIZE_MAX;     // bytes the link sends at each logger_port_bulk_left call (SIZE_MAX: at once)
    size_t bulk_polls = 0;           // logger_port_bulk_left calls (the app waiting for room)
    std::vector<uint8_t> eeprom;     // the last image saved
    bool save_ok = true;
    uint16_t i2c_khz = 0;
    bool sampling = false;
    LoggerPlan plan;
    std::deque<LoggerSample> samples;
    std::deque<LoggerEdge> edges;
    uint8_t run = 0;
    uint8_t wheel_decoder = LOGGER_WHEELS_PCINT_X4;
    uint8_t wheel_errors = 0;     // the board's uncounted transitions, mod 256
    int starts = 0;
    int stops = 0;
};
extern FakePorts fake;

// The fake link sends up to n bytes of what waits, in order (text and bulk runs alike).
static inline void fake_uart_send(size_t n)
{
    while (n > 0 && !fake.tx.empty()) {
        FakeTx& t = fake.tx.front();
        if (t.data == nullptr) {
            fake.out += t.text;
            n = t.text.size() >= n ? 0 : n - t.text.size();
            fake.tx.pop_front();
            continue;
        }
        size_t k = t.len < n ? t.len : n;
        fake.out.append(reinterpret_cast<const char*>(t.data), k);
        t.data += k;
        t.len -= k;
        n -= k;
        if (t.len == 0) {
            fake.tx.pop_front();
        }
    }
}

// Bulk bytes that wait for the fake link.
static inline size_t fake_bulk_left()
{
    size_t n = 0;
    for (const FakeTx& t : fake.tx) {
        n += t.data ? t.len : 0;
    }
    return n;
}

// Lets the link send everything, then takes every complete line out of fake.out (a `read` reply's raw bytes go to
// *raw when given: the last one's).
static inline std::vector<FakeLine> fake_lines(std::string* raw = nullptr, std::vector<std::string>* raws = nullptr)
{
    fake_uart_send(SIZE_MAX);
    std::vector<FakeLine> lines;
    size_t nl;
    while ((nl = fake.out.find('\n')) != std::string::npos) {
        FakeLine l = fake_line(fake.out.substr(0, nl));
        fake.out.erase(0, nl + 1);
        if (l.ok() && l.words.size() > 1 && l.words[1] == "read") {
            size_t n = l.num("length");
            if (raw) {
                *raw = fake.out.substr(0, n);
            }
            if (raws) {
                raws->push_back(fake.out.substr(0, n));
            }
            fake.out.erase(0, n);
        }
        lines.push_back(l);
    }
    return lines;
}

// The rig: card, sensors, the app, and time.
struct Harness {
    static const uint32_t CARD_BLOCKS = 81920;  // 40 MiB: two logs of the default 16 MiB fit
    SdFakeCard card{SdFakeCard::SDHC, CARD_BLOCKS};
    SdSpiBus sd_bus;
    FakeI2cBus i2c;
    SensorBus i2c_bus;
    LoggerBuses buses;
    FakeI2cDevice joint{0x36, FakeI2cDevice::ALWAYS};
    FakeI2cDevice head_ag{0x6B, FakeI2cDevice::CTRL_BIT};
    FakeI2cDevice head_m{0x1E, FakeI2cDevice::MSB_FLAG};
    FakeI2cDevice tail_ag{0x6A, FakeI2cDevice::CTRL_BIT};
    FakeI2cDevice tail_m{0x1C, FakeI2cDevice::MSB_FLAG};
    FakeI2cDevice rtc{0x68, FakeI2cDevice::ALWAYS};
    LoggerApp* app;
    uint32_t now_us = 1000;
    int seq = 0;

    explicit Harness(const std::vector<uint8_t>& image = std::vector<uint8_t>(PARAM_TABLE_IMAGE_SIZE, 0xFF))
    {
        RamDisk staging(CARD_BLOCKS);
        storage_format(staging, 2048, CARD_BLOCKS - 2048, 8);
        memcpy(card.block(0), staging.data.data(), staging.data.size());
        sd_bus = card.bus(true);
        joint.regs[0x0B] = 0x20;  // AS5600 STATUS: magnet detected
        joint.regs[0x0C] = 0x0F;  // RAW ANGLE 4000
        joint.regs[0x0D] = 0xA0;
        head_ag.regs[0x0F] = tail_ag.regs[0x0F] = 0x68;  // WHO_AM_I
        head_m.regs[0x0F] = tail_m.regs[0x0F] = 0x3D;
        rtc.regs[0x02] = 0xE0;  // the PCF8523's power-on values: Control_3 (PM 111), ...
        rtc.regs[0x03] = 0x80;  // ... Seconds with OS (the time is not valid), 2000-01-01, a Saturday
        rtc.regs[0x06] = 0x01;
        rtc.regs[0x07] = 0x06;
        rtc.regs[0x08] = 0x01;
        for (FakeI2cDevice* d : {&joint, &head_ag, &head_m, &tail_ag, &tail_m, &rtc}) {
            i2c.add(d);
        }
        i2c_bus = i2c.bus();
        buses.sd = &sd_bus;
        buses.i2c = &i2c_bus;
        fake = FakePorts();
        app = new LoggerApp;
        logger_app_init(app, &buses, image.data(), image.size(), now_us, "test");
    }
    ~Harness() { delete app; }
    Harness(const Harness&) = delete;
    Harness& operator=(const Harness&) = delete;

    // Boots as main() does: init (in the constructor), then the probe; returns the boot lines.
    std::vector<FakeLine> boot()
    {
        logger_app_probe(app, now_us);
        return fake_lines();
    }

    // Sends one framed request and returns every line that came back (async messages, the reply).
    std::vector<FakeLine> send(const std::string& text, std::string* raw = nullptr)
    {
        type(text);
        return fake_lines(raw);
    }

    // Sends one framed request; what comes back stays in the fake link (fake_lines takes it).
    void type(const std::string& text)
    {
        seq = (seq + 1) & 0xFF;
        for (char c : fake_request(seq, text)) {
            logger_app_byte(app, (uint8_t)c, now_us);
        }
    }

    // The reply to a request (its seq), ignoring async messages.
    FakeLine request(const std::string& text, std::string* raw = nullptr)
    {
        for (const FakeLine& l : send(text, raw)) {
            if (l.seq == seq) {
                return l;
            }
        }
        return FakeLine();
    }

    // One tick as the board takes it: the encoders, the RUN line, the plan's reads from the fake devices.
    LoggerSample tick(uint16_t fl, uint16_t fr, uint16_t r, bool imu)
    {
        LoggerSample s;
        memset(&s, 0, sizeof(s));
        s.t_us = now_us;
        s.wheel_raw[0] = fl;
        s.wheel_raw[1] = fr;
        s.wheel_raw[2] = r;
        s.run = fake.run;
        s.imu = imu;
        memset(s.status, LOGGER_XFER_SKIPPED, sizeof(s.status));
        uint8_t end = imu ? fake.plan.n_total : fake.plan.n_every;
        for (uint8_t i = 0; i < end; i++) {
            const LoggerXfer& x = fake.plan.xfer[i];
            s.status[i] = i2c.transfer(false, x.addr, x.reg, s.data + x.offset, x.n);
            s.dt_us[i] = (uint16_t)(100 + 200 * i);
        }
        return s;
    }

    // Queues a tick (IMU ticks as the plan's imu_div says) and lets the main loop run.
    void step(uint16_t fl, uint16_t fr, uint16_t r, uint32_t tick_index)
    {
        fake.samples.push_back(tick(fl, fr, r, tick_index % fake.plan.imu_div == 0));
        poll(5000);
    }

    // Time passes (the card's clock too), then a main-loop pass.
    void poll(uint32_t us)
    {
        now_us += us;
        card.advance_us(us);
        logger_app_poll(app, now_us);
    }
};

// A whole file through `read` in chunks of `chunk` bytes, each checked against its CRC-16; empty on any error.
static inline std::string fake_download(Harness& h, const std::string& name, uint32_t size, uint32_t chunk = 4096)
{
    std::string data;
    while (data.size() < size) {
        std::string raw;
        FakeLine l = h.request("read " + name + " " + std::to_string(data.size()) + " " + std::to_string(chunk), &raw);
        if (!l.ok() || raw.size() != l.num("length")) {
            return std::string();
        }
        char crc[5];
        snprintf(crc, sizeof(crc), "%04X", proto_crc16_update(PROTO_CRC16_INIT, raw.data(), raw.size()));
        if (l.fields.at("crc") != crc) {
            return std::string();
        }
        data += raw;
    }
    return data;
}

// The CRC-32 chain a reader checks: every block valid and block k+1's crc32_prev the CRC-32 of blocks 0..k.
static inline bool fake_chain_ok(const std::string& file, uint32_t* file_crc32)
{
    uint32_t crc = 0;
    for (size_t at = 0; at + 512 <= file.size(); at += 512) {
        const uint8_t* b = reinterpret_cast<const uint8_t*>(file.data()) + at;
        if (!logfmt_block_valid(b) || logfmt_get_u32(b + LOGFMT_OFF_CRC32_PREV) != crc
            || logfmt_get_u32(b + LOGFMT_OFF_SEQ) != at / 512) {
            return false;
        }
        *file_crc32 = crc;
        crc = logfmt_crc32_update(crc, b, 512);
    }
    return true;
}

// The records of one stream in a log file's data blocks, as raw payloads.
static inline std::vector<std::string> fake_records(const std::string& file, uint8_t tag, uint8_t size)
{
    std::vector<std::string> out;
    for (size_t at = 0; at + 512 <= file.size(); at += 512) {
        const uint8_t* b = reinterpret_cast<const uint8_t*>(file.data()) + at;
        if (b[LOGFMT_OFF_KIND] != LOGFMT_KIND_DATA) {
            continue;
        }
        uint16_t used = logfmt_get_u16(b + LOGFMT_OFF_USED);
        for (uint16_t i = 0; i < used;) {
            uint8_t t = b[LOGFMT_HEAD_SIZE + i];
            uint8_t n = t == LOGFMT_STREAM_ENC ? sizeof(LogfmtEnc) : t == LOGFMT_STREAM_EVENT ? sizeof(LogfmtEvent)
                                                                                              : sizeof(LogfmtImu);
            if (t == tag) {
                out.push_back(std::string(reinterpret_cast<const char*>(b + LOGFMT_HEAD_SIZE + i + 1), size));
            }
            i = (uint16_t)(i + 1 + n);
        }
    }
    return out;
}

#endif
