// Host tests for logger_app: boot, commands, a whole log on a fake card, downloads, overruns and card faults.
#include <doctest/doctest.h>
#include <string.h>

#include "logger_fakes.h"

// ---- the ports logger_app.h asks for, as fakes (a broken expectation of a port fails the case) -----------------

#define LOGGER_PORTS_CHECK(ok, what) CHECK_MESSAGE((bool)(ok), what)
#include "logger_ports.h"

// ---- helpers ------------------------------------------------------------------------------------------------------

static bool has_async(const std::vector<FakeLine>& lines, const std::string& text)
{
    for (const FakeLine& l : lines) {
        if (l.seq == -2 && l.text == text) {
            return true;
        }
    }
    return false;
}

// Starts a log and checks the reply.
static FakeLine start_log(Harness& h, const char* trial = "T0042")
{
    std::vector<FakeLine> lines = h.send(std::string("start ") + trial);
    REQUIRE(has_async(lines, "state LOGGING NONE"));
    REQUIRE(lines.back().ok());
    return lines.back();
}

static LogfmtEnc enc_of(const std::string& payload)
{
    LogfmtEnc e;
    memcpy(&e, payload.data(), sizeof(e));
    return e;
}

// ---- boot and plain commands --------------------------------------------------------------------------------------

TEST_CASE("logger_app: boot message, the defaults warning, then the probe finds every part")
{
    Harness h;
    std::vector<FakeLine> lines = fake_lines();
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "boot mega_logger 0.1.0 2");
    CHECK(lines[1].text == "warn defaults blank");
    h.boot();
    CHECK(fake.i2c_khz == 400);
    FakeLine st = h.request("status");
    REQUIRE(st.ok());
    CHECK(st.fields["state"] == "IDLE");
    CHECK(st.fields["fault"] == "NONE");
    CHECK(st.fields["file"] == "-");
    CHECK(st.fields["card"] == "ok");
    CHECK(st.num("free_mb") > 0);
    CHECK(st.fields["joint"] == "ok");
    CHECK(st.fields["imu_head"] == "ok");
    CHECK(st.fields["imu_tail"] == "ok");
    CHECK(st.fields["rtc"] == "unset");
    CHECK(st.fields["run"] == "0");
}

TEST_CASE("logger_app: help, id, get, set and save as the spec says; a saved image boots without a warning")
{
    std::vector<uint8_t> image;
    {
        Harness h;
        h.boot();
        FakeLine help = h.request("help");
        CHECK(help.text == "ok help help id status get set save start stop ls rm read rtc zero selftest");
        FakeLine id = h.request("id");
        CHECK(id.text == "ok id board=mega_logger fw=0.1.0 proto=2 build=test");
        FakeLine all = h.request("get");
        CHECK(all.fields.size() == PROTO_PARAM_COUNT);
        CHECK(all.fields["sample_hz"] == "200");
        CHECK(all.fields["wheel_diameter_m"] == "0.07");
        CHECK(h.request("set amp_deg 30").text == "ok set amp_deg=30");
        CHECK(h.request("set sample_hz 500").text == "ok set sample_hz=500");
        CHECK(h.request("set sample_hz 5").err("OUT_OF_RANGE"));
        CHECK(h.request("set imu_div 1.5").err("BAD_ARG"));
        CHECK(h.request("set nope 1").err("UNKNOWN_PARAM"));
        CHECK(h.request("set i2c_khz 100").ok());
        CHECK(fake.i2c_khz == 100);
        CHECK(h.request("frobnicate").err("UNKNOWN_COMMAND"));
        CHECK(h.request("save").ok());
        image = fake.eeprom;
        fake.save_ok = false;
        CHECK(h.request("save").err("SAVE_FAILED"));
    }
    REQUIRE(image.size() == PARAM_TABLE_IMAGE_SIZE);
    Harness h(image);
    std::vector<FakeLine> lines = fake_lines();
    REQUIRE(lines.size() == 1);  // no warning
    FakeLine get = h.request("get amp_deg");
    CHECK(get.text == "ok get amp_deg=30");
    CHECK(h.request("get sample_hz").text == "ok get sample_hz=500");
}

TEST_CASE("logger_app: selftest and status name each part's health")
{
    Harness h;
    h.boot();
    h.tail_ag.present = false;
    h.joint.regs[0x0B] = 0x00;  // no magnet
    h.rtc.regs[0x03] = 0x00;   // the clock runs: valid
    FakeLine st = h.request("selftest");
    CHECK(st.text == "ok selftest card=ok joint=nomagnet imu_head=ok imu_tail=absent rtc=ok");
    h.head_m.regs[0x0F] = 0x00;  // the magnetometer is not an LSM9DS1's
    h.card.removed = true;
    st = h.request("selftest");
    CHECK(st.text == "ok selftest card=absent joint=nomagnet imu_head=error imu_tail=absent rtc=ok");
    CHECK(h.request("status").fields["card"] == "absent");
}

TEST_CASE("logger_app: rtc reads and sets the PCF8523; zero takes the AS5600's angle")
{
    Harness h;
    h.boot();
    FakeLine r = h.request("rtc");
    CHECK(r.fields["valid"] == "0");
    CHECK(h.request("rtc 946684799").err("OUT_OF_RANGE"));
    CHECK(h.request("rtc 4102444800").err("OUT_OF_RANGE"));
    r = h.request("rtc 1797336000");
    CHECK(r.text == "ok rtc unix_s=1797336000 valid=1");
    CHECK(h.request("rtc").text == "ok rtc unix_s=1797336000 valid=1");  // the fake clock does not tick
    CHECK(h.request("status").fields["rtc"] == "ok");
    FakeLine z = h.request("zero");
    CHECK(z.text == "ok zero joint_zero_raw=4000");
    CHECK(h.request("get joint_zero_raw").text == "ok get joint_zero_raw=4000");
    h.joint.present = false;
    CHECK(h.request("zero").err("SENSOR_ERROR"));
    h.rtc.present = false;
    CHECK(h.request("rtc").err("SENSOR_ERROR"));
}

// ---- a whole log ----------------------------------------------------------------------------------------------------

TEST_CASE("logger_app: a log from start to stop: header, records, RUN edges, trailer, ls and a verified download")
{
    Harness h;
    h.boot();
    REQUIRE(h.request("set file_mb 1").ok());
    REQUIRE(h.request("rtc 1797336000").ok());
    REQUIRE(h.request("set amp_deg 30").ok());
    FakeLine started = start_log(h);
    CHECK(started.text == "ok start file=LOG00001.BIN blocks=2048");
    CHECK(fake.sampling);
    CHECK(fake.plan.sample_hz == 200);
    CHECK(fake.plan.imu_div == 1);
    CHECK(fake.plan.n_every == 1);
    CHECK(fake.plan.n_total == 7);
    CHECK(h.request("status").fields["state"] == "LOGGING");
    CHECK(h.request("set amp_deg 20").err("BAD_STATE"));
    CHECK(h.request("ls").err("BAD_STATE"));
    CHECK(h.request("start T2").err("BAD_STATE"));

    // Front-left forward across the 16-bit wrap, front-right backward, rear still; RUN high from tick 100 to 200.
    const uint32_t TICKS = 300;
    uint16_t fl = 65000, fr = 10, r = 7;
    h.head_ag.put16_le(0x28 + 4, 8192);  // accel z: 1 g at 4 g full scale
    h.head_ag.regs[0x17] = 0x03;
    h.head_m.regs[0x27] = 0x08;
    for (uint32_t k = 0; k < TICKS; k++) {
        if (k == 100 || k == 200) {
            fake.run = k == 100;
            fake.edges.push_back({h.now_us + 2500, fake.run});
        }
        h.step(fl, fr, r, k);
        fl = (uint16_t)(fl + 400);
        fr = (uint16_t)(fr - 300);
    }
    FakeLine st = h.request("status");
    CHECK(st.num("samples") == TICKS);
    CHECK(st.num("overruns") == 0);
    CHECK(st.fields["run"] == "0");

    std::vector<FakeLine> lines = h.send("stop");
    CHECK(has_async(lines, "state IDLE NONE"));
    FakeLine stop = lines.back();
    REQUIRE(stop.ok());
    CHECK(stop.fields["file"] == "LOG00001.BIN");
    CHECK(stop.num("samples") == TICKS);
    CHECK(stop.num("overruns") == 0);
    CHECK_FALSE(fake.sampling);
    uint32_t blocks = stop.num("blocks");

    FakeLine ls = h.request("ls");
    CHECK(ls.fields["name"] == "LOG00001.BIN");
    CHECK(ls.num("count") == 1);
    CHECK(ls.num("size") == blocks * 512);
    CHECK(ls.fields["complete"] == "1");
    CHECK(ls.fields["crc32"] == stop.fields["crc32"]);
    CHECK(h.request("ls 1").err("NO_FILE"));

    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"), 4096);
    REQUIRE(file.size() == blocks * 512);
    uint32_t file_crc = 0;
    REQUIRE(fake_chain_ok(file, &file_crc));
    char crc_hex[9];
    snprintf(crc_hex, sizeof(crc_hex), "%08X", file_crc);
    CHECK(stop.fields["crc32"] == crc_hex);
    const uint8_t* b0 = reinterpret_cast<const uint8_t*>(file.data());
    CHECK(b0[LOGFMT_OFF_KIND] == LOGFMT_KIND_HEADER);
    const uint8_t* last = b0 + file.size() - 512;
    CHECK(last[LOGFMT_OFF_KIND] == LOGFMT_KIND_TRAILER);
    CHECK(logfmt_get_u16(last + LOGFMT_OFF_COUNT) == LOGFMT_END_STOP);
    CHECK(logfmt_get_u32(last + LOGFMT_OFF_WORD_A) == TICKS * 3 + 2);  // enc + 2 IMU per tick, 2 events
    CHECK(logfmt_get_u32(last + LOGFMT_OFF_WORD_B) == 0);
    std::string all_header;
    for (uint32_t i = 0; i < logfmt_get_u16(b0 + LOGFMT_OFF_COUNT); i++) {
        all_header += file.substr(i * 512 + 32, logfmt_get_u16(b0 + i * 512 + LOGFMT_OFF_USED));
    }
    CHECK(all_header.find("board mega_logger\nfw 0.1.0\nbuild test\nrtc 2026-12-15T12:00:00\n") != std::string::npos);
    CHECK(all_header.find("rate_hz 200\nimu_decimation 1\n") != std::string::npos);
    CHECK(all_header.find("cal wheel_counts_per_rev=20480\ncal wheel_diameter_um=70000\n") != std::string::npos);
    CHECK(all_header.find("cal accel_range_g=4\ncal gyro_range_dps=2000\ncal mag_range_gauss=4\n") != std::string::npos);
    CHECK(all_header.find("meta trial_id=T0042\nmeta amp_deg=30\nmeta freq_hz=1.5\nmeta beta_rad=0\n")
          != std::string::npos);
    CHECK(all_header.substr(all_header.size() - 4) == "end\n");

    std::vector<std::string> enc = fake_records(file, LOGFMT_STREAM_ENC, sizeof(LogfmtEnc));
    REQUIRE(enc.size() == TICKS);
    LogfmtEnc e0 = enc_of(enc[0]), e299 = enc_of(enc[TICKS - 1]);
    CHECK(+e0.wheel_fl_counts == 0);
    CHECK(+e299.wheel_fl_counts == 400 * (int32_t)(TICKS - 1));  // past the 16-bit wrap, extended
    CHECK(+e299.wheel_fr_counts == -300 * (int32_t)(TICKS - 1));
    CHECK(+e299.wheel_r_counts == 0);
    CHECK(+e299.joint_raw == 4000);
    CHECK(enc_of(enc[150]).flags == LOGFMT_ENC_RUN);
    CHECK(enc_of(enc[50]).flags == 0);
    std::vector<std::string> imu = fake_records(file, LOGFMT_STREAM_IMU_HEAD, sizeof(LogfmtImu));
    REQUIRE(imu.size() == TICKS);
    LogfmtImu i0;
    memcpy(&i0, imu[0].data(), sizeof(i0));
    CHECK(+i0.accel_z_raw == 8192);
    CHECK(i0.flags == (LOGFMT_IMU_XG_NEW | LOGFMT_IMU_MAG_NEW));
    CHECK(+i0.t_us == e0.t_us + 300);  // its accel/gyro read began 300 us after the tick (the fake's dt)
    CHECK(fake_records(file, LOGFMT_STREAM_IMU_TAIL, sizeof(LogfmtImu)).size() == TICKS);
    std::vector<std::string> ev = fake_records(file, LOGFMT_STREAM_EVENT, sizeof(LogfmtEvent));
    REQUIRE(ev.size() == 2);
    LogfmtEvent rise;
    memcpy(&rise, ev[0].data(), sizeof(rise));
    CHECK(rise.kind == LOGFMT_EVENT_RUN_EDGE);
    CHECK(+rise.value == 1);
    CHECK(+rise.t_us == +enc_of(enc[100]).t_us + 2500);

    // The next log takes the next number; stop when idle closes nothing.
    start_log(h, "T0043");
    h.step(0, 0, 0, 0);
    CHECK(h.request("stop").fields["file"] == "LOG00002.BIN");
    CHECK(h.request("stop").text == "ok stop file=- samples=0 blocks=0 overruns=0 crc32=-");
    CHECK(h.request("ls 1").fields["name"] == "LOG00002.BIN");
}

TEST_CASE("logger_app: the wheel decoder in status and the header; uncounted transitions logged as wheels errors")
{
    Harness h;
    fake.wheel_decoder = LOGGER_WHEELS_LS7366R_X4;
    fake.wheel_errors = 250;  // the board's count before the log: only changes during it are the log's
    h.boot();
    REQUIRE(h.request("set file_mb 1").ok());
    CHECK(h.request("status").fields["wheels"] == "ls7366r_x4");
    start_log(h);
    for (uint32_t k = 0; k < 20; k++) {
        if (k == 10) {
            fake.wheel_errors = 3;  // 9 transitions uncounted, across the 8-bit wrap
        }
        h.step((uint16_t)(100 * k), 0, 0, k);
    }
    std::vector<FakeLine> lines = h.send("stop");
    FakeLine stop = lines.back();
    REQUIRE(stop.ok());
    std::string file = fake_download(h, "LOG00001.BIN", stop.num("blocks") * 512, 4096);
    std::string header = file.substr(32, logfmt_get_u16(reinterpret_cast<const uint8_t*>(file.data()) + LOGFMT_OFF_USED));
    CHECK(header.find("cal wheel_decoder=1\n") != std::string::npos);
    std::vector<std::string> ev = fake_records(file, LOGFMT_STREAM_EVENT, sizeof(LogfmtEvent));
    REQUIRE(ev.size() == 1);
    LogfmtEvent e;
    memcpy(&e, ev[0].data(), sizeof(e));
    CHECK(e.kind == LOGFMT_EVENT_ERROR);
    CHECK(e.code == LOGFMT_CODE_WHEELS);
    CHECK(+e.value == 9);
    std::vector<std::string> enc = fake_records(file, LOGFMT_STREAM_ENC, sizeof(LogfmtEnc));
    CHECK(+e.t_us == +enc_of(enc[10]).t_us);
}

TEST_CASE("logger_app: IMUs every imu_div-th tick; failed reads repeat the last values and are flagged")
{
    Harness h;
    h.boot();
    REQUIRE(h.request("set imu_div 4").ok());
    h.tail_ag.present = false;  // the tail IMU is gone: not in the plan, no records
    start_log(h);
    CHECK(fake.plan.n_total == 4);
    h.head_ag.put16_le(0x18, -1234);  // gyro x
    for (uint32_t k = 0; k < 8; k++) {
        if (k == 4) {
            h.head_ag.present = false;  // this IMU tick's reads fail
            h.joint.present = false;
        }
        h.step(0, 0, 0, k);
        h.head_ag.present = true;
        h.joint.present = true;
    }
    FakeLine st = h.request("status");
    CHECK(st.fields["imu_tail"] == "absent");
    h.request("stop");
    FakeLine ls = h.request("ls");
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    std::vector<std::string> imu = fake_records(file, LOGFMT_STREAM_IMU_HEAD, sizeof(LogfmtImu));
    REQUIRE(imu.size() == 2);  // ticks 0 and 4
    LogfmtImu a, b;
    memcpy(&a, imu[0].data(), sizeof(a));
    memcpy(&b, imu[1].data(), sizeof(b));
    CHECK(+a.gyro_x_raw == -1234);
    CHECK((a.flags & LOGFMT_IMU_READ_ERR) == 0);
    CHECK(+b.gyro_x_raw == -1234);
    CHECK((b.flags & LOGFMT_IMU_READ_ERR) != 0);
    CHECK(fake_records(file, LOGFMT_STREAM_IMU_TAIL, sizeof(LogfmtImu)).empty());
    std::vector<std::string> enc = fake_records(file, LOGFMT_STREAM_ENC, sizeof(LogfmtEnc));
    REQUIRE(enc.size() == 8);
    CHECK((enc_of(enc[4]).flags & LOGFMT_ENC_JOINT_ERR) != 0);
    CHECK(+enc_of(enc[4]).joint_raw == 4000);  // the last good value
    CHECK((enc_of(enc[5]).flags & LOGFMT_ENC_JOINT_ERR) == 0);
    std::vector<std::string> ev = fake_records(file, LOGFMT_STREAM_EVENT, sizeof(LogfmtEvent));
    REQUIRE(ev.size() == 2);  // the joint and the head IMU turned bad: one error event each
    LogfmtEvent e;
    memcpy(&e, ev[0].data(), sizeof(e));
    CHECK(e.kind == LOGFMT_EVENT_ERROR);
    CHECK(e.code == LOGFMT_CODE_JOINT);
    CHECK(+e.value == SENSOR_ERR_NACK);
}

TEST_CASE("logger_app: a slow card fills the ring; what is lost is counted, in status, stop and the next block")
{
    Harness h;
    h.boot();
    start_log(h);
    uint32_t k = 0;
    for (; k < 20; k++) {
        h.step(0, 0, 0, k);
    }
    uint32_t taken = h.card.blocks_written;
    h.card.busy_us = 400000;  // the next block keeps the card busy for 0.4 s (sd_spi gives up after 0.6 s)
    for (; h.card.blocks_written == taken; k++) {
        h.step(0, 0, 0, k);
    }
    h.card.busy_us = 300;
    for (; k < 200; k++) {
        h.step(0, 0, 0, k);
    }
    FakeLine st = h.request("status");
    uint32_t overruns = st.num("overruns");
    CHECK(overruns > 0);
    CHECK(overruns < 80);  // 80 ticks of stall, the ring's 8 blocks rode out some of them
    CHECK(st.num("samples") + overruns == 200);
    CHECK(st.fields["state"] == "LOGGING");
    fake.samples.push_back(h.tick(0, 0, 0, false));
    fake.samples.back().lost = 3;  // and the board's queue lost three ticks meanwhile (two of them IMU ticks)
    fake.samples.back().lost_imu = 2;
    h.poll(5000);
    for (int i = 0; i < 200; i++) {
        h.poll(1000);
    }
    FakeLine stop = h.request("stop");
    REQUIRE(stop.ok());
    CHECK(stop.num("overruns") == overruns + 3);
    FakeLine ls = h.request("ls");
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    uint32_t crc = 0;
    REQUIRE(fake_chain_ok(file, &crc));
    const uint8_t* last = reinterpret_cast<const uint8_t*>(file.data()) + file.size() - 512;
    uint32_t dropped = logfmt_get_u32(last + LOGFMT_OFF_WORD_B);
    CHECK(dropped == overruns * 3 + 3 + 2 * 2);
    // The data block after the stall carries the drops before it.
    uint32_t seen = 0;
    for (size_t at = 0; at + 512 < file.size(); at += 512) {
        const uint8_t* b = reinterpret_cast<const uint8_t*>(file.data()) + at;
        if (b[LOGFMT_OFF_KIND] == LOGFMT_KIND_DATA) {
            uint32_t d = logfmt_get_u32(b + LOGFMT_OFF_WORD_B);
            CHECK(d >= seen);
            seen = d;
        }
    }
    CHECK(seen >= overruns * 3);  // the stall's drops; the board queue's, at the last tick, may come after the last
    CHECK(seen <= dropped);       // data block began: the trailer counts them all
    // The ticks, less those lost, with their IMU records (the last tick had none), and one card_slow event.
    CHECK(logfmt_get_u32(last + LOGFMT_OFF_WORD_A) == (200 + 1 - overruns) * 3 - 2 + 1);
    // The event says how many ticks the slow card cost and when the first of them was: the gap in the enc records.
    std::vector<std::string> ev = fake_records(file, LOGFMT_STREAM_EVENT, sizeof(LogfmtEvent));
    REQUIRE(ev.size() == 1);
    LogfmtEvent e;
    memcpy(&e, ev[0].data(), sizeof(e));
    CHECK(e.kind == LOGFMT_EVENT_ERROR);
    CHECK(e.code == LOGFMT_CODE_CARD_SLOW);
    CHECK(+e.value == static_cast<int32_t>(overruns));
    std::vector<std::string> enc = fake_records(file, LOGFMT_STREAM_ENC, sizeof(LogfmtEnc));
    size_t gaps = 0;
    for (size_t i = 1; i < enc.size(); i++) {
        uint32_t before = enc_of(enc[i - 1]).t_us, after = enc_of(enc[i]).t_us;
        if (after - before != 5000 && i + 1 < enc.size()) {  // the last tick follows the board queue's own loss
            gaps++;
            CHECK(+e.t_us == before + 5000);
            CHECK((after - before) / 5000 - 1 == overruns);
        }
    }
    CHECK(gaps == 1);
}

// ---- downloads and deletion -----------------------------------------------------------------------------------------

TEST_CASE("logger_app: read gives any range of a file with its CRC-16, and refuses what is not there")
{
    Harness h;
    h.boot();
    start_log(h);
    for (uint32_t k = 0; k < 60; k++) {
        h.step((uint16_t)k, 0, 0, k);
    }
    h.request("stop");
    FakeLine ls = h.request("ls");
    uint32_t size = ls.num("size");
    std::string whole = fake_download(h, "LOG00001.BIN", size, 4096);
    REQUIRE(whole.size() == size);
    CHECK(fake_download(h, "LOG00001.BIN", size, 1000) == whole);  // unaligned chunks
    std::string raw;
    FakeLine r = h.request("read log00001.bin 700 4096", &raw);  // names are case-insensitive
    REQUIRE(r.ok());
    CHECK(r.fields["name"] == "LOG00001.BIN");
    CHECK(r.num("offset") == 700);
    CHECK(raw == whole.substr(700, 4096));
    r = h.request("read LOG00001.BIN " + std::to_string(size - 10) + " 4096", &raw);
    CHECK(r.num("length") == 10);  // clipped at the end
    CHECK(raw == whole.substr(size - 10));
    CHECK(h.request("read LOG00001.BIN " + std::to_string(size) + " 16").err("OUT_OF_RANGE"));
    CHECK(h.request("read LOG00001.BIN 0 0").err("OUT_OF_RANGE"));
    CHECK(h.request("read LOG00001.BIN 0 4097").err("OUT_OF_RANGE"));
    CHECK(h.request("read LOG00009.BIN 0 16").err("NO_FILE"));
    CHECK(h.request("read LOG00001.BIN 0").text == "err BAD_ARG usage: read FILE OFFSET LENGTH");
    CHECK(h.request("read ../x 0 16").text == "err BAD_ARG '../x' is not a name (1..15 of A-Z a-z 0-9 . _ -)");
    CHECK(h.request("read LOG00001.BIN -1 16").text == "err BAD_ARG '-1' is not a whole number 0..4294967295");
    CHECK(h.request("rm ../x").text == "err BAD_ARG '../x' is not a name (1..15 of A-Z a-z 0-9 . _ -)");
    CHECK(h.request("rm").text == "err BAD_ARG usage: rm FILE");
    CHECK(h.request("ls x").text == "err BAD_ARG 'x' is not a whole number 0..4294967295");
    CHECK(h.request("start ../x").text == "err BAD_ARG '../x' is not a name (1..15 of A-Z a-z 0-9 . _ -)");
    CHECK(h.request("set sample_hz ../x").text == "err BAD_ARG '../x' is not an integer");
    CHECK(h.request("rm LOG00009.BIN").err("NO_FILE"));
    uint32_t free_before = h.request("status").num("free_mb");
    CHECK(h.request("rm LOG00001.BIN").ok());
    CHECK(h.request("ls").err("NO_FILE"));
    CHECK(h.request("status").num("free_mb") >= free_before);
    h.card.removed = true;
    CHECK(h.request("ls").err("NO_CARD"));
    CHECK(h.request("start T1").err("NO_CARD"));
}

// A card formatted as the harness formats it, with files written by hand: name -> (its clusters in chain order, size).
struct HandFile {
    const char* raw11;
    std::vector<uint32_t> clusters;
    uint32_t size;
};

// Puts the files on the harness's card (before boot); returns each file's bytes (a pattern, different per file).
static std::vector<std::string> hand_card(Harness& h, const std::vector<HandFile>& files, StorageLayout* layout = nullptr)
{
    RamDisk staging(Harness::CARD_BLOCKS);
    StorageLayout l = storage_format(staging, 2048, Harness::CARD_BLOCKS - 2048, 8);
    if (layout) {
        *layout = l;
    }
    std::vector<std::string> contents;
    for (size_t k = 0; k < files.size(); k++) {
        const HandFile& f = files[k];
        uint8_t* e = staging.block(l.data_block) + 32 * k;
        memset(e, 0, 32);
        memcpy(e, f.raw11, 11);
        e[11] = 0x20;
        storage_put16(e + 20, (uint16_t)(f.clusters[0] >> 16));
        storage_put16(e + 26, (uint16_t)f.clusters[0]);
        storage_put32(e + 28, f.size);
        std::string bytes;
        for (size_t i = 0; i < f.clusters.size(); i++) {
            uint32_t c = f.clusters[i];
            storage_set_fat_entry(staging, l, c, i + 1 < f.clusters.size() ? f.clusters[i + 1] : 0x0FFFFFFFUL);
            uint8_t* data = staging.block(l.data_block + (c - 2) * 8);
            for (size_t j = 0; j < 8 * 512 && bytes.size() < f.size; j++) {
                data[j] = (uint8_t)((bytes.size() * 131 + bytes.size() / 509 + 17 * k) & 0xFF);
                bytes += (char)data[j];
            }
        }
        contents.push_back(bytes);
    }
    memcpy(h.card.block(0), staging.data.data(), staging.data.size());
    return contents;
}

// Types `read` requests for these (offset, length) ranges back to back while the link sends slowly, then checks that
// every reply came in order with the card's bytes and their CRC-16.
static void check_pipelined(Harness& h, const std::string& name, const std::string& file,
                            const std::vector<std::pair<uint32_t, uint32_t>>& ranges)
{
    fake.uart_step = 37;
    for (const auto& r : ranges) {
        h.type("read " + name + " " + std::to_string(r.first) + " " + std::to_string(r.second));
        CHECK(fake_bulk_left() > 0);  // the command returned with its chunk still on its way
    }
    fake.uart_step = SIZE_MAX;
    std::vector<std::string> raws;
    std::vector<FakeLine> lines = fake_lines(nullptr, &raws);
    REQUIRE(lines.size() == ranges.size());
    REQUIRE(raws.size() == ranges.size());
    for (size_t i = 0; i < ranges.size(); i++) {
        CAPTURE(i);
        REQUIRE(lines[i].ok());
        CHECK(lines[i].num("offset") == ranges[i].first);
        std::string want = file.substr(ranges[i].first, ranges[i].second);
        CHECK(lines[i].num("length") == want.size());
        CHECK(raws[i] == want);
        char crc[5];
        snprintf(crc, sizeof(crc), "%04X", proto_crc16_update(PROTO_CRC16_INIT, raws[i].data(), raws[i].size()));
        CHECK(lines[i].fields.at("crc") == crc);
    }
}

TEST_CASE("logger_app: reads stream through the FIFO while the link sends: pipelined, wrapping, unaligned, exact")
{
    Harness h;
    h.boot();
    start_log(h);
    for (uint32_t k = 0; k < 400; k++) {
        h.step((uint16_t)(3 * k), (uint16_t)k, 0, k);
    }
    h.request("stop");
    uint32_t size = h.request("ls").num("size");
    REQUIRE(size >= 8 * 4096);
    std::string whole = fake_download(h, "LOG00001.BIN", size, 4096);
    REQUIRE(whole.size() == size);
    std::vector<std::pair<uint32_t, uint32_t>> ranges;
    for (uint32_t at = 0; at < size; at += 4096) {
        ranges.push_back({at, 4096});
    }
    size_t polls = fake.bulk_polls;
    check_pipelined(h, "LOG00001.BIN", whole, ranges);
    CHECK(fake.bulk_polls > polls);  // it waited for the link to free room
    // Chunks of every size and alignment: the FIFO's head wraps at every place, blocks are split at its end.
    ranges.clear();
    uint32_t at = 700;
    for (uint32_t n : {1000u, 4096u, 1u, 511u, 513u, 4095u, 2048u, 3333u, 4096u, 256u, 4096u}) {
        ranges.push_back({at, n});
        at += n;
    }
    ranges.push_back({size - 10, 4096});  // clipped at the end
    ranges.push_back({0, 4096});          // back to the start
    check_pipelined(h, "log00001.bin", whole, ranges);
    // Another command waits for the chunks in flight (its I/O reuses the FIFO's memory), then answers after them.
    fake.uart_step = 37;
    h.type("read LOG00001.BIN 0 4096");
    h.type("read LOG00001.BIN 4096 4096");
    h.type("ls");
    fake.uart_step = SIZE_MAX;
    std::vector<std::string> raws;
    std::vector<FakeLine> lines = fake_lines(nullptr, &raws);
    REQUIRE(lines.size() == 3);
    REQUIRE(raws.size() == 2);
    CHECK(raws[0] == whole.substr(0, 4096));
    CHECK(raws[1] == whole.substr(4096, 4096));
    CHECK(lines[2].ok());
    CHECK(lines[2].words[1] == "ls");
    CHECK(lines[2].fields.at("complete") == "1");
}

TEST_CASE("logger_app: a download maps the file once, and reads each chunk with one multi-block read")
{
    Harness h;
    // 300 contiguous clusters (1.2 MB): more than one mapping step of 128 clusters, merged into one run.
    std::vector<uint32_t> run;
    for (uint32_t c = 10; c < 310; c++) {
        run.push_back(c);
    }
    std::vector<std::string> files = hand_card(h, {{"BIG     BIN", run, 300 * 4096 - 100}});
    const std::string& big = files[0];
    h.boot();
    int reads_before = h.card.count_command(17);
    int streams_before = h.card.count_command(18);
    std::string got = fake_download(h, "BIG.BIN", (uint32_t)big.size(), 4096);
    CHECK(got == big);
    int fs_reads = h.card.count_command(17) - reads_before;
    CHECK(fs_reads >= 1 + 3);  // the directory, then the FAT in steps of 128 clusters
    CHECK(fs_reads <= 1 + 6);
    CHECK(h.card.count_command(18) - streams_before == 300);
    CHECK(h.card.count_command(12) == h.card.count_command(18));
    // Anywhere in the file again: no more FAT reads (one contiguous run), backwards included.
    reads_before = h.card.count_command(17);
    std::string raw;
    FakeLine r = h.request("read BIG.BIN 4096 4096", &raw);
    REQUIRE(r.ok());
    CHECK(raw == big.substr(4096, 4096));
    r = h.request("read BIG.BIN 1000000 4096", &raw);
    CHECK(raw == big.substr(1000000, 4096));
    CHECK(h.card.count_command(17) == reads_before);
    // Any other command forgets the mapping: the next read looks the file up again.
    h.request("status");
    r = h.request("read BIG.BIN 0 16", &raw);
    CHECK(raw == big.substr(0, 16));
    CHECK(h.card.count_command(17) > reads_before);
}

TEST_CASE("logger_app: a fragmented file reads right run by run, forwards, backwards and across the runs")
{
    Harness h;
    std::vector<std::string> files = hand_card(h, {{"FRAG    BIN", {40, 41, 42, 60, 50, 51, 70}, 7 * 4096 - 300},
                                                   {"LOG00001BIN", {100, 101}, 8192}});
    const std::string& frag = files[0];
    h.boot();
    CHECK(fake_download(h, "FRAG.BIN", (uint32_t)frag.size(), 4096) == frag);
    CHECK(fake_download(h, "FRAG.BIN", (uint32_t)frag.size(), 1000) == frag);  // chunks across the jumps
    std::vector<std::pair<uint32_t, uint32_t>> ranges = {{20000, 4096}, {3000, 4096}, {12000, 2000}, {0, 4096},
                                                         {24000, 4096}, {4096, 4096}};
    check_pipelined(h, "FRAG.BIN", frag, ranges);
    // Two files in turn: each read of the other file looks it up.
    std::string raw;
    REQUIRE(h.request("read LOG00001.BIN 100 200", &raw).ok());
    CHECK(raw == files[1].substr(100, 200));
    REQUIRE(h.request("read FRAG.BIN 12300 200", &raw).ok());
    CHECK(raw == frag.substr(12300, 200));
    // A chain shorter than the size says: a card error, not bytes from elsewhere.
    Harness bad;
    hand_card(bad, {{"SHORT   BIN", {40, 41}, 3 * 4096}});
    bad.boot();
    CHECK(bad.request("read SHORT.BIN 0 4096").ok());
    CHECK(bad.request("read SHORT.BIN 8192 4096").err("CARD_ERROR"));
}

TEST_CASE("logger_app: a card error in the middle of a chunk: an error reply after the chunks before, intact")
{
    Harness h;
    std::vector<uint32_t> run;
    for (uint32_t c = 10; c < 20; c++) {
        run.push_back(c);
    }
    StorageLayout l;
    std::vector<std::string> files = hand_card(h, {{"LOG00001BIN", run, 10 * 4096}}, &l);
    h.boot();
    h.card.error_token_block = l.data_block + (10 - 2) * 8 + 8 + 3;  // the 4th block of the second chunk
    fake.uart_step = 37;
    h.type("read LOG00001.BIN 0 4096");
    h.type("read LOG00001.BIN 4096 4096");
    fake.uart_step = SIZE_MAX;
    std::string raw;
    std::vector<FakeLine> lines = fake_lines(&raw);
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].ok());
    CHECK(raw == files[0].substr(0, 4096));
    CHECK(lines[1].err("CARD_ERROR"));
    h.card.error_token_block = 0xFFFFFFFFUL;  // the card recovers: mounted afresh, the download goes on
    FakeLine r = h.request("read LOG00001.BIN 4096 4096", &raw);
    REQUIRE(r.ok());
    CHECK(raw == files[0].substr(4096, 4096));
    CHECK(h.request("status").fields.at("card") == "ok");
}

TEST_CASE("logger_app: start refuses a file the card has no room for")
{
    Harness h;
    h.boot();
    REQUIRE(h.request("set file_mb 64").ok());
    CHECK(h.request("start T1").err("CARD_FULL"));
    CHECK(h.request("status").fields["state"] == "IDLE");
    CHECK_FALSE(fake.sampling);
}

// ---- card faults ------------------------------------------------------------------------------------------------------

TEST_CASE("logger_app: the preallocated file fills up: trailer, FILE_FULL latched, stop clears it")
{
    Harness h;
    h.boot();
    REQUIRE(h.request("set file_mb 1").ok());
    start_log(h);
    std::vector<FakeLine> lines;
    uint32_t k = 0;
    for (; k < 20000 && !has_async(lines, "state FAULT FILE_FULL"); k++) {
        h.step(0, 0, 0, k);
        std::vector<FakeLine> more = fake_lines();
        lines.insert(lines.end(), more.begin(), more.end());
    }
    REQUIRE(has_async(lines, "state FAULT FILE_FULL"));
    CHECK_FALSE(fake.sampling);
    FakeLine st = h.request("status");
    CHECK(st.fields["state"] == "FAULT");
    CHECK(st.fields["fault"] == "FILE_FULL");
    CHECK(st.num("blocks") == 2048);
    CHECK(h.request("start T2").err("BAD_STATE"));
    FakeLine ls = h.request("ls");  // allowed in FAULT
    CHECK(ls.num("size") == 2048 * 512);
    CHECK(ls.fields["complete"] == "1");
    std::vector<FakeLine> stop = h.send("stop");
    CHECK(has_async(stop, "state IDLE NONE"));
    CHECK(stop.back().num("blocks") == 2048);
    CHECK(stop.back().fields["crc32"] == ls.fields["crc32"]);
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    uint32_t crc = 0;
    REQUIRE(fake_chain_ok(file, &crc));
    const uint8_t* last = reinterpret_cast<const uint8_t*>(file.data()) + file.size() - 512;
    CHECK(logfmt_get_u16(last + LOGFMT_OFF_COUNT) == LOGFMT_END_CARD_FULL);
}

TEST_CASE("logger_app: a write error ends the log with a trailer where the refused block was")
{
    Harness h;
    h.boot();
    start_log(h);
    int blocks_before = (int)h.card.data_blocks_seen;
    h.card.write_error_at = blocks_before + 5;  // the 6th data block after the header is refused
    std::vector<FakeLine> lines;
    for (uint32_t k = 0; k < 400 && !has_async(lines, "state FAULT CARD_WRITE_ERROR"); k++) {
        h.step(0, 0, 0, k);
        std::vector<FakeLine> more = fake_lines();
        lines.insert(lines.end(), more.begin(), more.end());
    }
    REQUIRE(has_async(lines, "state FAULT CARD_WRITE_ERROR"));
    CHECK_FALSE(fake.sampling);
    FakeLine ls = h.request("ls");
    CHECK(ls.fields["complete"] == "1");
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    uint32_t crc = 0;
    REQUIRE(fake_chain_ok(file, &crc));
    const uint8_t* last = reinterpret_cast<const uint8_t*>(file.data()) + file.size() - 512;
    CHECK(last[LOGFMT_OFF_KIND] == LOGFMT_KIND_TRAILER);
    CHECK(logfmt_get_u16(last + LOGFMT_OFF_COUNT) == LOGFMT_END_CARD_ERROR);
    uint32_t header_blocks = logfmt_get_u16(reinterpret_cast<const uint8_t*>(file.data()) + LOGFMT_OFF_COUNT);
    CHECK(file.size() / 512 == header_blocks + 5 + 1);  // the header, the 5 data blocks taken, the trailer
    FakeLine stop = h.request("stop");
    CHECK(stop.num("blocks") == header_blocks + 6);
    CHECK(h.request("status").fields["state"] == "IDLE");
    start_log(h, "T0043");  // and the card is used again
    CHECK(h.request("stop").fields["file"] == "LOG00002.BIN");
}

TEST_CASE("logger_app: a card pulled while logging: CARD_REMOVED, and its blocks stay readable once it is back")
{
    Harness h;
    h.boot();
    start_log(h);
    for (uint32_t k = 0; k < 100; k++) {
        h.step(0, 0, 0, k);
    }
    uint32_t written = h.request("status").num("blocks");
    REQUIRE(written > 6);
    h.card.removed = true;
    std::vector<FakeLine> lines;
    for (uint32_t k = 100; k < 200 && !has_async(lines, "state FAULT CARD_REMOVED"); k++) {
        h.step(0, 0, 0, k);
        std::vector<FakeLine> more = fake_lines();
        lines.insert(lines.end(), more.begin(), more.end());
    }
    REQUIRE(has_async(lines, "state FAULT CARD_REMOVED"));
    FakeLine st = h.request("status");
    CHECK(st.fields["card"] == "absent");
    uint32_t kept = st.num("blocks");
    CHECK(kept >= written);
    CHECK(h.request("ls").err("NO_CARD"));
    h.card.removed = false;  // back in the socket
    FakeLine stop = h.request("stop");
    CHECK(stop.fields["crc32"] == "-");
    CHECK(stop.num("blocks") == kept);
    FakeLine ls = h.request("ls");
    CHECK(ls.num("size") == kept * 512);  // the size was set once the card answered again
    CHECK(ls.fields["complete"] == "0");
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    uint32_t crc = 0;
    CHECK(fake_chain_ok(file, &crc));
}

TEST_CASE("logger_app: a card that refuses the trailer too gets it, and the log's size, at stop once it takes writes")
{
    Harness h;
    h.boot();
    start_log(h);
    for (uint32_t k = 0; k < 30; k++) {
        h.step(0, 0, 0, k);
    }
    uint32_t written = h.request("status").num("blocks");
    h.card.limit_block = h.app->extent.first_block + written + 2;  // every write from two blocks on fails
    std::vector<FakeLine> lines;
    for (uint32_t k = 30; k < 400 && !has_async(lines, "state FAULT CARD_WRITE_ERROR"); k++) {
        h.step(0, 0, 0, k);
        std::vector<FakeLine> more = fake_lines();
        lines.insert(lines.end(), more.begin(), more.end());
    }
    REQUIRE(has_async(lines, "state FAULT CARD_WRITE_ERROR"));
    FakeLine ls = h.request("ls");
    CHECK(ls.fields["complete"] == "0");
    CHECK(ls.num("size") == 2048u * 512u * 16u);  // still the preallocation: the trailer is not there yet
    h.card.limit_block = 0xFFFFFFFFUL;  // the card takes writes again
    FakeLine stop = h.request("stop");
    CHECK(stop.num("blocks") == written + 3);
    CHECK(stop.fields["crc32"] != "-");
    ls = h.request("ls");
    CHECK(ls.fields["complete"] == "1");
    CHECK(ls.num("size") == (written + 3) * 512);
    CHECK(ls.fields["crc32"] == stop.fields["crc32"]);
    std::string file = fake_download(h, "LOG00001.BIN", ls.num("size"));
    uint32_t crc = 0;
    CHECK(fake_chain_ok(file, &crc));
}
