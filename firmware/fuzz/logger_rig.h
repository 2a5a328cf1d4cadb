// The logger fuzz targets' rig: logger_app's ports as fakes (as its host tests define them), the fake SD card of
// firmware/tests/test_storage with a small FAT32 volume holding one finished log, the fake sensors, and the check of
// what the logger writes. Included by one harness per target (it defines the ports).
#ifndef FUZZ_LOGGER_RIG_H
#define FUZZ_LOGGER_RIG_H

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <string>
#include <vector>

#include "fuzz_check.h"
#include "proto_frame.h"
#include "proto_text.h"

// The ports logger_app.h asks for, as the logger's host tests define them; a broken expectation is a finding.
#define LOGGER_PORTS_CHECK(ok, what) FUZZ_CHECK(ok, what)
#include "../tests/test_logger_app/logger_ports.h"

// ---- the rig --------------------------------------------------------------------------------------------------------

static const uint32_t RIG_CARD_BLOCKS = 4096;  // 2 MiB: a 1 MiB log fits once
static const uint32_t RIG_VOLUME_BLOCK = 64;

// Card, sensors and the app; the card's blocks are a copy of the pristine image.
struct LoggerRig {
    SdFakeCard card{SdFakeCard::SDHC, 0};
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
    uint32_t ticks = 0;

    LoggerRig(uint8_t* blocks, LoggerApp* a) : app(a)
    {
        card.attach(blocks, RIG_CARD_BLOCKS);
        sd_bus = card.bus(true);
        joint.regs[0x0B] = 0x20;  // AS5600 STATUS: magnet detected
        joint.regs[0x0C] = 0x0F;
        joint.regs[0x0D] = 0xA0;
        head_ag.regs[0x0F] = tail_ag.regs[0x0F] = 0x68;  // WHO_AM_I
        head_m.regs[0x0F] = tail_m.regs[0x0F] = 0x3D;
        rtc.regs[0x03] = 0x80;  // the time is not valid until `rtc` sets it
        rtc.regs[0x06] = 0x01;
        rtc.regs[0x08] = 0x01;
        for (FakeI2cDevice* d : {&joint, &head_ag, &head_m, &tail_ag, &tail_m, &rtc}) {
            i2c.add(d);
        }
        i2c_bus = i2c.bus();
        buses.sd = &sd_bus;
        buses.i2c = &i2c_bus;
        fake = FakePorts();
        std::vector<uint8_t> blank(PARAM_TABLE_IMAGE_SIZE, 0xFF);
        logger_app_init(app, &buses, blank.data(), blank.size(), now_us, "fuzz");
        logger_app_probe(app, now_us);
    }

    void poll(uint32_t us)
    {
        now_us += us;
        card.advance_us(us);
        logger_app_poll(app, now_us);
    }

    // One sample tick as the board takes it (when sampling), then a main-loop pass.
    void tick()
    {
        if (fake.sampling && fake.samples.size() < 64) {
            LoggerSample s;
            memset(&s, 0, sizeof(s));
            s.t_us = now_us;
            s.wheel_raw[0] = (uint16_t)(ticks * 7);
            s.wheel_raw[1] = (uint16_t)(ticks * 5);
            s.wheel_raw[2] = (uint16_t)(ticks * 3);
            s.run = fake.run;
            s.imu = fake.plan.imu_div && ticks % fake.plan.imu_div == 0;
            memset(s.status, LOGGER_XFER_SKIPPED, sizeof(s.status));
            uint8_t end = s.imu ? fake.plan.n_total : fake.plan.n_every;
            for (uint8_t i = 0; i < end; i++) {
                const LoggerXfer& x = fake.plan.xfer[i];
                FUZZ_CHECK(x.offset + x.n <= LOGGER_SAMPLE_DATA_MAX, "a planned read fits the sample");
                s.status[i] = i2c.transfer(false, x.addr, x.reg, s.data + x.offset, x.n);
                s.dt_us[i] = (uint16_t)(100 + 200 * i);
            }
            fake.samples.push_back(s);
            ticks++;
        }
        poll(5000);
    }

    void type(const char* text)
    {
        for (const char* p = text; *p; p++) {
            logger_app_byte(app, (uint8_t)*p, now_us);
        }
        poll(1000);
    }
};

static std::vector<uint8_t> pristine;  // the card after formatting and one whole log
static const bool verbose = getenv("FUZZ_VERBOSE") != nullptr;  // print every line the logger writes

// Formats the card and records one short log on it (the files `ls`, `read` and `rm` find).
static void make_pristine()
{
    RamDisk staging(RIG_CARD_BLOCKS);
    storage_format(staging, RIG_VOLUME_BLOCK, RIG_CARD_BLOCKS - RIG_VOLUME_BLOCK, 1);
    pristine = staging.data;
    LoggerApp* app = new LoggerApp;
    {
        LoggerRig rig(pristine.data(), app);
        rig.type("set file_mb 1\n");
        rig.type("start T0001\n");
        for (int i = 0; i < 300; i++) {
            rig.tick();
        }
        rig.type("stop\n");
        FUZZ_CHECK(fake.out.find("ok stop") != std::string::npos, "the pristine card's log closes");
    }
    delete app;
}

// Checks the complete lines in fake.out, dropping them (and a `read` reply's bytes); returns the replies (not "$!!"
// async messages) and the seq of the last one.
static int check_lines(int16_t* last_seq)
{
    fake_uart_send(SIZE_MAX);
    int replies = 0;
    size_t nl;
    while ((nl = fake.out.find('\n')) != std::string::npos) {
        std::string line = fake.out.substr(0, nl);
        fake.out.erase(0, nl + 1);
        if (verbose) {
            fprintf(stderr, "< %s\n", line.c_str());
        }
        FUZZ_CHECK(!line.empty() && proto_text_printable(line.data(), line.size()), "replies are printable lines");
        ProtoFrame frame;
        FUZZ_CHECK(proto_frame_parse(line.data(), line.size(), &frame) == PROTO_FRAME_OK, "every frame is valid");
        if (frame.seq == PROTO_SEQ_ASYNC) {
            continue;
        }
        replies++;
        *last_seq = frame.seq;
        std::string payload(frame.payload, frame.len);
        if (payload.compare(0, 8, "ok read ") == 0) {
            size_t at = payload.find(" length=");
            size_t crc_at = payload.find(" crc=");
            FUZZ_CHECK(at != std::string::npos && crc_at != std::string::npos, "a read reply gives length and crc");
            size_t n = strtoul(payload.c_str() + at + 8, nullptr, 10);
            FUZZ_CHECK(n > 0 && n <= PROTO_CHUNK_MAX && fake.out.size() >= n, "a read's bytes follow its reply");
            uint16_t crc = proto_crc16_update(PROTO_CRC16_INIT, fake.out.data(), n);
            FUZZ_CHECK(crc == strtoul(payload.c_str() + crc_at + 5, nullptr, 16), "a read's bytes match its crc");
            fake.out.erase(0, n);
        }
    }
    return replies;
}

#endif
