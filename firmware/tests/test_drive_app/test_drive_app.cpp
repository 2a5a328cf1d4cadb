// Host tests for drive_app: boot, every command accepted and refused, the calibration and its faults against a
// simulated tail between stops, the gait, the tracking fault and the recovery, and the parameter store.
#include <doctest/doctest.h>
#include <math.h>
#include <string.h>

#include <algorithm>
#include <string>

#include "drive_fakes.h"
#include "proto_cmd.h"

DriveFakePorts fake;

// ---- the ports drive_app.h asks for, as fakes --------------------------------------------------------------------

void drive_port_write(const char* data, size_t len)
{
    fake.out.append(data, len);
}

bool drive_port_save(const uint8_t* image, size_t len)
{
    fake.eeprom.assign(image, image + len);
    fake.saves++;
    return fake.save_ok;
}

// ---- helpers ------------------------------------------------------------------------------------------------------

static std::string name_of(uint8_t table, uint8_t code)
{
    char name[PROTO_NAME_SIZE];
    proto_name_copy(name, sizeof(name), table, code);
    return name;
}

static std::string param_name(uint8_t code)
{
    return name_of(PROTO_NAMES_PARAM, code);
}

static std::string state_name(uint8_t code)
{
    return name_of(PROTO_NAMES_STATE, code);
}

// Every line is framed right: the CRC of each reply and message checks.
static void check_frames(const std::vector<FakeLine>& lines)
{
    for (const FakeLine& l : lines) {
        CHECK_MESSAGE(l.frame_ok, l.text);
    }
}

// A calibrated drive at rest in READY, its boot and calibration lines taken.
static void calibrated(DriveHarness& h)
{
    REQUIRE(h.calibrate());
    h.run_ms(200);
    h.lines();
}

// The tail angle the firmware commands, in degrees (its reference in units u).
static double ref_deg(const DriveHarness& h)
{
    return h.app.phi_ref_u / DRIVE_APP_UNITS_PER_RAD / FAKE_DEG;
}

// ---- boot and the plain commands ----------------------------------------------------------------------------------

TEST_CASE("drive_app: boot message, the defaults warning of a blank EEPROM, IDLE with the motor off")
{
    DriveHarness h;
    std::vector<FakeLine> lines = h.lines();
    check_frames(lines);
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].seq == PROTO_SEQ_ASYNC);
    CHECK(lines[0].text == "boot redboard_drive 0.1.0 " + std::to_string(PROTO_VERSION));
    CHECK(lines[1].text == "warn defaults blank");
    h.run_ms(100);
    CHECK(h.out.duty_q14 == 0);
    CHECK_FALSE(h.out.run_line);
    FakeLine st = h.status();
    REQUIRE(st.ok());
    CHECK(st.fields["state"] == "IDLE");
    CHECK(st.fields["fault"] == "NONE");
    CHECK(st.num("t_ms") == 100);
    CHECK(st.fields["span_deg"] == "0");
    CHECK(st.fields["top_rad_s"] == "0");
    CHECK(st.fields["amp_run_deg"] == "0");
}

TEST_CASE("drive_app: a corrupt parameter image boots with the defaults and says why")
{
    ProtoParamValues p;
    param_table_defaults(&p);
    p.amp_deg = 30.0f;
    std::vector<uint8_t> image(PARAM_TABLE_IMAGE_SIZE);
    REQUIRE(param_table_encode(&p, image.data(), image.size()) == PARAM_TABLE_IMAGE_SIZE);
    image[5] ^= 0x01;
    DriveHarness h(image);
    std::vector<FakeLine> lines = h.lines();
    REQUIRE(lines.size() == 2);
    CHECK(lines[1].text == "warn defaults bad_crc");
    CHECK(h.request("get amp_deg").text == "ok get amp_deg=25");
}

TEST_CASE("drive_app: help lists the commands, id names the drive and its rig, a plain request gets a plain reply")
{
    DriveHarness h;
    h.lines();
    CHECK(h.request("help").text == "ok help help id status get set save calibrate run stop telemetry");
    CHECK(h.request("id").text
          == "ok id board=redboard_drive fw=0.1.0 proto=" + std::to_string(PROTO_VERSION) + " build=test motor_counts_per_rev=3200 gear_motor_teeth=35 "
             "gear_tail_teeth=95");
    h.type_raw("status\r\n");  // a person at a serial monitor: a plain line gets a plain reply
    std::vector<FakeLine> plain = h.lines();
    REQUIRE(plain.size() == 1);
    CHECK(plain[0].seq == PROTO_SEQ_PLAIN);
    CHECK(plain[0].text.rfind("ok status state=IDLE fault=NONE ", 0) == 0);
    CHECK(h.request("help me").err("BAD_ARG"));
}

TEST_CASE("drive_app: get gives every parameter in table order, or one; unknown names and bad arguments refused")
{
    DriveHarness h;
    h.lines();
    FakeLine all = h.request("get");
    REQUIRE(all.ok());
    REQUIRE(all.words.size() == 2 + PROTO_PARAM_COUNT);
    ProtoParamValues defaults;
    param_table_defaults(&defaults);
    for (uint8_t i = 0; i < PROTO_PARAM_COUNT; i++) {
        std::string w = all.words[2 + i];
        CAPTURE(w);
        CHECK(w.substr(0, w.find('=')) == param_name(i));
        CHECK(strtod(w.substr(w.find('=') + 1).c_str(), nullptr) == doctest::Approx(param_table_get(&defaults, i)));
    }
    CHECK(all.fields["amp_deg"] == "25");
    CHECK(all.fields["kv"] == "0.13");
    CHECK(all.fields["track_err_time_ms"] == "300");
    CHECK(h.request("get freq_hz").text == "ok get freq_hz=1.5");
    CHECK(h.request("get FREQ_HZ").text == "ok get freq_hz=1.5");
    CHECK(h.request("get warp_factor").err("UNKNOWN_PARAM"));
    CHECK(h.request("get amp_deg freq_hz").err("BAD_ARG"));
}

TEST_CASE("drive_app: set stores a checked value; out of range, not a number, wrong type, unknown: nothing changes")
{
    DriveHarness h;
    h.lines();
    CHECK(h.request("set amp_deg 20").text == "ok set amp_deg=20");
    CHECK(h.request("set amp_deg 38.5").err("OUT_OF_RANGE"));
    CHECK(h.request("set amp_deg -1").err("OUT_OF_RANGE"));
    CHECK(h.request("set amp_deg twenty").err("BAD_ARG"));
    CHECK(h.request("set amp_deg").err("BAD_ARG"));
    CHECK(h.request("set track_err_time_ms 250.5").err("BAD_ARG"));  // an int parameter
    CHECK(h.request("set track_err_time_ms 9").err("OUT_OF_RANGE"));
    CHECK(h.request("set warp_factor 9").err("UNKNOWN_PARAM"));
    CHECK(h.request("set calib_duty 0.61").err("OUT_OF_RANGE"));
    CHECK(h.request("get amp_deg").text == "ok get amp_deg=20");
    CHECK(h.request("get track_err_time_ms").text == "ok get track_err_time_ms=300");
    CHECK(h.app.params.amp_deg == 20.0f);
    CHECK(h.request("set beta_rad -1.23456").text == "ok set beta_rad=-1.2346");
}

TEST_CASE("drive_app: a refused or corrupt request changes nothing and gets its error with its seq")
{
    DriveHarness h;
    h.lines();
    h.type_raw("$2A set amp_deg 10*0000\n");
    std::vector<FakeLine> lines = h.lines();
    REQUIRE(lines.size() == 1);
    CHECK(lines[0].seq == 0x2A);
    CHECK(lines[0].err("BAD_CRC"));
    CHECK(h.request("frobnicate").err("UNKNOWN_COMMAND"));
    h.type_raw(std::string(80, 'x') + "\n");
    lines = h.lines();
    REQUIRE(lines.size() == 1);
    CHECK(lines[0].err("TOO_LONG"));
    CHECK(h.request("get amp_deg").text == "ok get amp_deg=25");
}

// ---- parameter store ----------------------------------------------------------------------------------------------

TEST_CASE("drive_app: save writes the parameter image; the drive boots from it without a warning; a failed save says so")
{
    std::vector<uint8_t> image;
    {
        DriveHarness h;
        h.lines();
        REQUIRE(h.request("set amp_deg 30").ok());
        REQUIRE(h.request("set track_err_time_ms 450").ok());
        REQUIRE(h.request("set calib_duty 0.3").ok());
        CHECK(h.request("save").text == "ok save");
        CHECK(fake.saves == 1);
        image = fake.eeprom;
        REQUIRE(image.size() == PARAM_TABLE_IMAGE_SIZE);
        ProtoParamValues back;
        REQUIRE(param_table_decode(&back, image.data(), image.size()) == PARAM_TABLE_OK);
        CHECK(back.amp_deg == 30.0f);
        CHECK(back.track_err_time_ms == 450.0f);
        fake.save_ok = false;
        CHECK(h.request("save").err("SAVE_FAILED"));
    }
    DriveHarness h(image);
    std::vector<FakeLine> lines = h.lines();
    REQUIRE(lines.size() == 1);  // the boot message, no warning
    CHECK(lines[0].text == "boot redboard_drive 0.1.0 " + std::to_string(PROTO_VERSION));
    CHECK(h.request("get amp_deg").text == "ok get amp_deg=30");
    CHECK(h.request("get track_err_time_ms").text == "ok get track_err_time_ms=450");
    // The saved seek duty drives the calibration.
    REQUIRE(h.request("calibrate").ok());
    h.run_ms(5);
    CHECK(h.out.duty_q14 == (int16_t)lround(0.3 * DRIVE_PID_DUTY_ONE));
}

// ---- calibration --------------------------------------------------------------------------------------------------

TEST_CASE("drive_app: calibrate finds both stops, measures the span and the top speed, and holds the centre")
{
    DriveHarness h;
    h.lines();
    h.plant.phi_rad = -12.0 * FAKE_DEG;  // powered up off-centre
    h.plant.pos_stop_rad = 43.0 * FAKE_DEG;
    h.plant.neg_stop_rad = -35.0 * FAKE_DEG;
    std::vector<FakeLine> lines = h.send("calibrate");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "ok calibrate");  // the reply first, then the state message
    CHECK(lines[1].text == "state CALIBRATING NONE");
    // The steps, as the duty and the tail show them: + at calib_duty until the + stop, - until the - stop, then the
    // centre with the motor easing off.
    double max_phi = -1e9, min_phi = 1e9;
    int16_t max_duty = 0, min_duty = 0;
    bool neg_before_pos = false;
    h.on_tick = [&](const DriveTick& t) {
        max_duty = std::max(max_duty, t.duty_q14);
        min_duty = std::min(min_duty, t.duty_q14);
        max_phi = std::max(max_phi, t.phi_deg);
        min_phi = std::min(min_phi, t.phi_deg);
        neg_before_pos = neg_before_pos || (t.duty_q14 < 0 && max_phi < 42.9);
    };
    REQUIRE(h.run_until(PROTO_STATE_READY, 20000));
    h.on_tick = nullptr;
    CHECK(max_duty == (int16_t)lround(0.25 * DRIVE_PID_DUTY_ONE));
    CHECK(min_duty == -max_duty);
    CHECK(max_phi == doctest::Approx(43.0));
    CHECK(min_phi == doctest::Approx(-35.0));
    CHECK_FALSE(neg_before_pos);
    lines = h.lines();
    check_frames(lines);
    CHECK(fake_async(lines) == std::vector<std::string>{"state READY NONE"});

    h.run_ms(500);  // READY holds the centre: the stops' middle, 4 deg
    CHECK(fabs(h.plant.phi_rad / FAKE_DEG - 4.0) <= 0.25);
    FakeLine st = h.status();
    CHECK(st.fields["state"] == "READY");
    CHECK(st.real("span_deg") == doctest::Approx(78.0).epsilon(0.002));
    CHECK(fabs(st.real("phi_deg") - (h.plant.phi_rad / FAKE_DEG - 4.0)) <= 0.05);
    // The top speed: the seek's speed (7.7 rad/s x (0.25 - 0.05 friction)) over its duty.
    CHECK(st.real("top_rad_s") == doctest::Approx(7.7 * 0.20 / 0.25).epsilon(0.02));
    CHECK(st.real("amp_run_deg") == 25.0);
    CHECK_FALSE(h.out.run_line);
}

TEST_CASE("drive_app: recalibrating from READY finds the centre again after the encoder's zero moved")
{
    DriveHarness h;
    calibrated(h);
    h.plant.zero_counts += 700;  // counts lost or gained: the firmware's centre is off by 700 counts
    h.run_ms(500);
    CHECK(fabs(h.plant.phi_rad / FAKE_DEG) > 20.0);
    REQUIRE(h.calibrate());
    h.run_ms(500);
    CHECK(fabs(h.plant.phi_rad / FAKE_DEG) <= 0.25);
}

TEST_CASE("drive_app: stop aborts a calibration: IDLE, the motor off, not calibrated")
{
    DriveHarness h;
    h.lines();
    REQUIRE(h.request("calibrate").ok());
    h.run_ms(300);
    CHECK(h.out.duty_q14 != 0);
    std::vector<FakeLine> lines = h.send("stop");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "state IDLE NONE");  // the state message before the reply
    CHECK(lines[1].text == "ok stop");
    h.run_ms(10);
    CHECK(h.out.duty_q14 == 0);
    FakeLine st = h.status();
    CHECK(st.fields["state"] == "IDLE");
    CHECK(st.fields["span_deg"] == "0");
    CHECK(h.request("run").err("BAD_STATE"));
}

TEST_CASE("drive_app: calibrate is refused while calibrating, running or stopping")
{
    DriveHarness h;
    h.lines();
    REQUIRE(h.request("calibrate").ok());
    h.run_ms(10);
    FakeLine again = h.request("calibrate");
    CHECK(again.err("BAD_STATE"));
    CHECK(again.text == "err BAD_STATE calibrate not allowed in CALIBRATING");
    REQUIRE(h.run_until(PROTO_STATE_READY, 20000));
    REQUIRE(h.request("run").ok());
    h.run_ms(100);
    CHECK(h.request("calibrate").err("BAD_STATE"));
    REQUIRE(h.request("stop").ok());
    h.run_ms(100);
    CHECK(h.app.state == PROTO_STATE_STOPPING);
    CHECK(h.request("calibrate").err("BAD_STATE"));
}

// Brings a fresh drive into state (a name of the spec's); the lines on the way taken.
static void enter_state(DriveHarness& h, const std::string& state)
{
    if (state == "FAULT") {
        h.plant.encoder_dead = true;
        REQUIRE(h.request("calibrate").ok());
        REQUIRE(h.run_until(PROTO_STATE_FAULT, 5000));
    } else if (state == "CALIBRATING") {
        REQUIRE(h.request("calibrate").ok());
        h.run_ms(10);
    } else if (state != "IDLE") {
        calibrated(h);
        if (state != "READY") {
            REQUIRE(h.request("run").ok());
            h.run_ms(200);
        }
        if (state == "STOPPING") {
            REQUIRE(h.request("stop").ok());
        }
    }
    h.lines();
    REQUIRE(h.status().fields["state"] == state);
}

TEST_CASE("drive_app: each command in each state: accepted where the spec says, BAD_STATE elsewhere with no effect")
{
    // The spec's table (docs/protocol.md): the states each request is accepted in. calibrate, run and stop, accepted,
    // change the state: their own cases check them.
    static const char* const ANY = "IDLE CALIBRATING READY RUNNING STOPPING FAULT";
    static const char* const SETTLED = "IDLE READY FAULT";
    struct Row {
        const char* request;
        const char* states;
    };
    static const Row ROWS[] = {
        {"help", ANY}, {"id", ANY}, {"status", ANY}, {"get amp_deg", ANY}, {"get", ANY},
        {"set amp_deg 20", SETTLED}, {"set telemetry_hz 0", ANY},  // telemetry_hz is live
        {"save", SETTLED}, {"telemetry 0", ANY}, {"calibrate", SETTLED}, {"run", "READY"},
    };
    for (const char* state : {"IDLE", "CALIBRATING", "READY", "RUNNING", "STOPPING", "FAULT"}) {
        DriveHarness h;
        enter_state(h, state);
        for (const Row& row : ROWS) {
            std::string request = row.request;
            std::string cmd = request.substr(0, request.find(' '));
            bool accepted = (" " + std::string(row.states) + " ").find(" " + std::string(state) + " ") != std::string::npos;
            if (accepted && (cmd == "calibrate" || cmd == "run")) {
                continue;
            }
            CAPTURE(state);
            CAPTURE(request);
            float amp_deg = h.app.params.amp_deg;
            int saves = fake.saves;
            FakeLine reply = h.request(request);
            if (accepted) {
                CHECK(reply.ok());
            } else {
                CHECK(reply.text == "err BAD_STATE " + cmd + " not allowed in " + state);
                CHECK(h.app.params.amp_deg == amp_deg);
                CHECK(fake.saves == saves);
            }
            CHECK(h.lines().empty());  // no state message
            CHECK(state_name(h.app.state) == state);
        }
    }
}

// The fault a calibration ends in on a plant set up by setup (before calibrate) and change (each tick while
// calibrating, with the calibration's step), with the motor off and the RUN line low from the fault on.
static std::string calib_fault(const std::function<void(TailPlant&)>& setup,
                               const std::function<void(TailPlant&, uint8_t)>& change = nullptr,
                               uint32_t* fault_ms = nullptr)
{
    DriveHarness h;
    h.lines();
    setup(h.plant);
    REQUIRE(h.request("calibrate").ok());
    uint32_t start_us = h.now_us;
    bool off_after_fault = true;
    h.on_tick = [&](const DriveTick& t) {
        if (h.app.state == PROTO_STATE_FAULT) {
            off_after_fault = off_after_fault && t.duty_q14 == 0 && !t.run_line;
        } else if (change) {
            change(h.plant, h.app.calib.state);
        }
    };
    if (!h.run_until(PROTO_STATE_FAULT, 30000)) {
        return "no fault, state " + h.status().fields["state"];
    }
    if (fault_ms) {
        *fault_ms = (h.now_us - start_us) / 1000;
    }
    h.run_ms(100);
    CHECK(off_after_fault);
    std::vector<std::string> async = fake_async(h.lines());
    REQUIRE(!async.empty());
    FakeLine st = h.status();
    CHECK(st.fields["state"] == "FAULT");
    CHECK(st.fields["duty"] == "0");
    CHECK(st.fields["span_deg"] == "0");
    CHECK(async.back() == "state FAULT " + st.fields["fault"]);  // the fault notice
    return st.fields["fault"];
}

TEST_CASE("drive_app: calibration faults: encoder, motor, stops, span, centre, each with its own code")
{
    uint32_t ms = 0;
    SUBCASE("an encoder that never counts, the motor turning (its current low)")
    {
        CHECK(calib_fault([](TailPlant& p) { p.encoder_dead = true; }, nullptr, &ms) == "ENCODER_DISCONNECTED");
        CHECK(ms <= 2 * CALIB_DEFAULT_PROBE_TIME_US / 1000 + 5);  // both probes, then the verdict
    }
    SUBCASE("an encoder that never counts, on a board without the current sense")
    {
        CHECK(calib_fault([](TailPlant& p) {
                  p.encoder_dead = true;
                  p.current_sense = false;
              }) == "ENCODER_DISCONNECTED");
    }
    SUBCASE("an encoder that counts backwards")
    {
        CHECK(calib_fault([](TailPlant& p) { p.encoder_reversed = true; }) == "ENCODER_DISCONNECTED");
    }
    SUBCASE("a motor that does not move: the stall current through both probes")
    {
        CHECK(calib_fault([](TailPlant& p) { p.seized = true; }, nullptr, &ms) == "MOTOR_SEIZED");
        CHECK(ms <= 2 * CALIB_DEFAULT_PROBE_TIME_US / 1000 + 5);
    }
    SUBCASE("no + stop within the travel limit")
    {
        CHECK(calib_fault([](TailPlant& p) { p.has_pos_stop = false; }) == "STOP_NOT_FOUND_POS");
    }
    SUBCASE("no - stop within the travel limit")
    {
        CHECK(calib_fault([](TailPlant& p) { p.has_neg_stop = false; }) == "STOP_NOT_FOUND_NEG");
    }
    SUBCASE("the + stop not reached within the seek time (a tail too slow)")
    {
        CHECK(calib_fault([](TailPlant& p) {
                  p.top_rad_s = 0.5;  // 5.7 deg/s at the seek duty: the probe passes, 80 deg take 14 s
                  p.phi_rad = -35.0 * FAKE_DEG;
                  p.pos_stop_rad = 45.0 * FAKE_DEG;
              },
                          nullptr, &ms)
              == "STOP_NOT_FOUND_POS");
        CHECK(ms >= CALIB_DEFAULT_SEEK_TIME_US / 1000);
        CHECK(ms <= CALIB_DEFAULT_SEEK_TIME_US / 1000 + 2 * CALIB_DEFAULT_PROBE_TIME_US / 1000);
    }
    SUBCASE("the - stop not reached within the seek time (slowed after the + stop)")
    {
        CHECK(calib_fault([](TailPlant&) {},
                          [](TailPlant& p, uint8_t step) {
                              if (step == CALIB_SEEK_NEG) {
                                  p.top_rad_s = 0.5;
                              }
                          })
              == "STOP_NOT_FOUND_NEG");
    }
    SUBCASE("stops too close together")
    {
        CHECK(calib_fault([](TailPlant& p) {
                  p.pos_stop_rad = 15.0 * FAKE_DEG;
                  p.neg_stop_rad = -15.0 * FAKE_DEG;
              }) == "SPAN_TOO_SMALL");
    }
    SUBCASE("stops too far apart")
    {
        CHECK(calib_fault([](TailPlant& p) {
                  p.pos_stop_rad = 55.0 * FAKE_DEG;
                  p.neg_stop_rad = -55.0 * FAKE_DEG;
              }) == "SPAN_TOO_LARGE");
    }
    SUBCASE("the tail blocked on its way to the centre")
    {
        CHECK(calib_fault([](TailPlant&) {},
                          [](TailPlant& p, uint8_t step) {
                              p.jammed = p.jammed || (step == CALIB_CENTER && p.phi_rad < 30.0 * FAKE_DEG);
                          })
              == "STALL_DURING_RUN");
    }
    SUBCASE("the centre not settled within the centring time (a tail that creeps)")
    {
        CHECK(calib_fault([](TailPlant&) {},
                          [](TailPlant& p, uint8_t step) {
                              if (step == CALIB_CENTER) {
                                  p.top_rad_s = 0.35;  // 4 deg/s at the centring's largest duty: 10 s to the centre
                              }
                          })
              == "CENTER_NOT_REACHED");
    }
}

TEST_CASE("drive_app: a calibration fault clears with stop (IDLE) or with a new calibrate")
{
    DriveHarness h;
    h.lines();
    h.plant.encoder_dead = true;
    REQUIRE(h.request("calibrate").ok());
    REQUIRE(h.run_until(PROTO_STATE_FAULT, 5000));
    h.lines();
    CHECK(h.request("run").err("BAD_STATE"));
    CHECK(h.request("set amp_deg 20").ok());  // set and save work in FAULT
    CHECK(h.request("save").ok());
    std::vector<FakeLine> lines = h.send("stop");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "state IDLE NONE");
    CHECK(lines[1].text == "ok stop");
    REQUIRE(h.request("calibrate").ok());
    REQUIRE(h.run_until(PROTO_STATE_FAULT, 5000));
    h.plant.encoder_dead = false;  // the connector pushed back in
    h.lines();
    lines = h.send("calibrate");
    REQUIRE(lines.size() == 2);
    CHECK(lines[1].text == "state CALIBRATING NONE");
    CHECK(h.status().fields["fault"] == "NONE");
    REQUIRE(h.run_until(PROTO_STATE_READY, 20000));
}

// ---- the gait -----------------------------------------------------------------------------------------------------

TEST_CASE("drive_app: run is refused until calibrated, and when the amplitude or the frequency is out of range")
{
    DriveHarness h;
    h.lines();
    CHECK(h.request("run").text == "err BAD_STATE run not allowed in IDLE");
    calibrated(h);  // the stops at +-40 deg: half-span 40
    REQUIRE(h.request("set amp_deg 38").ok());
    REQUIRE(h.request("set amp_margin_deg 3").ok());
    FakeLine r = h.request("run");
    CHECK(r.err("OUT_OF_RANGE"));  // 38 + the 3 deg margin is beyond the stop
    CHECK(r.text == "err OUT_OF_RANGE amp_too_large");
    REQUIRE(h.request("set amp_margin_deg 1.5").ok());
    REQUIRE(h.request("set freq_hz 2.2").ok());
    r = h.request("run");
    CHECK(r.text == "err OUT_OF_RANGE freq_too_high");  // above freq_max_hz 2
    h.run_ms(100);
    CHECK(h.status().fields["state"] == "READY");
    CHECK_FALSE(h.out.run_line);
}

TEST_CASE("drive_app: run ramps in the sine and reaches amp_deg; stop ramps it out to READY; RUN high in between")
{
    DriveHarness h;
    calibrated(h);
    REQUIRE(h.request("set amp_deg 20").ok());
    REQUIRE(h.request("set freq_hz 1").ok());
    std::vector<FakeLine> lines = h.send("run");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "state RUNNING NONE");
    CHECK(lines[1].text == "ok run");
    // The ramp: the first period's peak reference well below the amplitude; after it, the reference's.
    double first_peak = 0.0;
    h.on_tick = [&](const DriveTick& t) {
        CHECK(t.run_line);
        first_peak = std::max(first_peak, fabs(ref_deg(h)));
    };
    h.run_ms(500);
    CHECK(first_peak < 15.0);
    // Steady: after the ramp and a few periods of the amplitude loop the tail's swing is amp_deg; the tracking error
    // stays small.
    h.run_ms(4500);
    double err_max = 0.0;
    h.on_tick = [&](const DriveTick& t) {
        err_max = std::max(err_max, fabs(ref_deg(h) - t.phi_deg));
        CHECK(t.run_line);
    };
    FakeSwing swing = h.swing_ms(2000);
    CHECK(swing.amp_deg() == doctest::Approx(20.0).epsilon(0.01));
    CHECK(fabs(swing.mid_deg()) < 0.5);  // about the centre
    CHECK(err_max < 1.0);
    FakeLine st = h.status();
    CHECK(st.fields["state"] == "RUNNING");
    CHECK(h.request("set amp_deg 10").err("BAD_STATE"));  // not a live parameter
    CHECK(h.request("save").err("BAD_STATE"));
    CHECK(h.request("run").err("BAD_STATE"));
    h.on_tick = nullptr;
    h.lines();

    lines = h.send("stop");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "state STOPPING NONE");
    CHECK(lines[1].text == "ok stop");
    uint32_t stop_us = h.now_us;
    uint32_t ready_us = 0;
    bool run_line_while_stopping = true;
    h.on_tick = [&](const DriveTick& t) {
        if (h.app.state == PROTO_STATE_STOPPING) {
            run_line_while_stopping = run_line_while_stopping && t.run_line;
        } else if (ready_us == 0) {
            ready_us = t.t_us;
            CHECK_FALSE(t.run_line);
        }
    };
    h.run_ms(1500);
    CHECK(run_line_while_stopping);
    CHECK(ready_us - stop_us == doctest::Approx(1e6).epsilon(0.01));  // over ramp_s
    CHECK(fake_async(h.lines()) == std::vector<std::string>{"state READY NONE"});
    h.run_ms(500);
    CHECK(fabs(h.plant.phi_rad / FAKE_DEG) < 0.5);
    CHECK(h.request("stop").ok());  // stop in READY: nothing
    CHECK(h.app.state == PROTO_STATE_READY);
}

TEST_CASE("drive_app: duty_max set in READY bounds the next run's duty; set back to 1, the duty goes beyond")
{
    DriveHarness h;
    calibrated(h);
    REQUIRE(h.request("set duty_max 0.3").ok());
    REQUIRE(h.request("set freq_hz 2").ok());
    REQUIRE(h.request("set track_err_limit_deg 45").ok());
    REQUIRE(h.request("run").ok());
    int16_t peak = 0;
    h.on_tick = [&](const DriveTick& t) { peak = std::max(peak, (int16_t)abs(t.duty_q14)); };
    h.run_ms(3000);
    CHECK(abs(peak - 0.3 * DRIVE_PID_DUTY_ONE) <= 1);
    REQUIRE(h.request("stop").ok());
    REQUIRE(h.run_until(PROTO_STATE_READY, 3000));
    REQUIRE(h.request("set duty_max 1").ok());
    REQUIRE(h.request("run").ok());
    peak = 0;
    h.run_ms(3000);
    CHECK(peak > (int16_t)lround(0.45 * DRIVE_PID_DUTY_ONE));
}

TEST_CASE("drive_app: a motor too slow for the gait: the governor lowers the amplitude, and the run reaches it")
{
    DriveHarness h;
    h.plant.top_rad_s = 4.0;
    calibrated(h);
    FakeLine st = h.status();
    double top = st.real("top_rad_s");
    CHECK(top == doctest::Approx(4.0 * 0.20 / 0.25).epsilon(0.02));
    // 25 deg at 1.5 Hz needs 4.1 rad/s at its fastest: the drive asks 0.95 of its top speed.
    double amp_run = st.real("amp_run_deg");
    CHECK(amp_run == doctest::Approx(0.95 * top / (2 * M_PI * 1.5) / FAKE_DEG).epsilon(0.002));
    REQUIRE(h.request("run").ok());
    h.run_ms(6000);
    FakeSwing swing = h.swing_ms(2000);
    CHECK(swing.amp_deg() == doctest::Approx(amp_run).epsilon(0.01));
    CHECK(h.app.state == PROTO_STATE_RUNNING);
}

TEST_CASE("drive_app: the amplitude loop brings a heavy tail's fundamental to amp_deg, where the controller overshoots")
{
    DriveHarness h;
    h.plant.tau_s = 0.08;  // four times the inertia: at 2 Hz the closed loop alone swings 5 % wide
    calibrated(h);
    REQUIRE(h.request("set freq_hz 2").ok());
    REQUIRE(h.request("set amp_deg 20").ok());
    REQUIRE(h.request("run").ok());
    h.run_ms(6000);
    // The fundamental over four whole periods: the in-phase and quadrature sums of the tail angle at 2 Hz.
    double in_phase = 0.0, quadrature = 0.0;
    int n = 0;
    h.on_tick = [&](const DriveTick& t) {
        double turn = 2.0 * M_PI * 2.0 * t.t_us * 1e-6;
        in_phase += t.phi_deg * sin(turn);
        quadrature += t.phi_deg * cos(turn);
        n++;
    };
    h.run_ms(2000);
    CHECK(2.0 * hypot(in_phase, quadrature) / n == doctest::Approx(20.0).epsilon(0.005));
}

// ---- the tracking fault and the recovery ----------------------------------------------------------------------------

TEST_CASE("drive_app: a tail held while running faults TRACKING_ERROR after track_err_time_ms; stop clears it to IDLE")
{
    DriveHarness h;
    calibrated(h);
    REQUIRE(h.request("set track_err_time_ms 100").ok());
    REQUIRE(h.request("run").ok());
    h.run_ms(3000);
    h.lines();
    h.plant.jammed = true;
    uint32_t over_since_us = 0, fault_us = 0;
    bool off_after_fault = true;
    h.on_tick = [&](const DriveTick& t) {
        if (h.app.state == PROTO_STATE_FAULT) {
            fault_us = fault_us ? fault_us : t.t_us;
            off_after_fault = off_after_fault && t.duty_q14 == 0 && !t.run_line;
            return;
        }
        double err_deg = fabs(ref_deg(h) - (h.plant.counts() - h.app.zero_counts) / DRIVE_APP_COUNTS_PER_RAD / FAKE_DEG);
        if (err_deg <= 8.0) {
            over_since_us = 0;
        } else if (over_since_us == 0) {
            over_since_us = t.t_us;
        }
    };
    h.run_ms(2000);
    REQUIRE(fault_us != 0);
    REQUIRE(over_since_us != 0);
    CHECK(fault_us - over_since_us >= 100000);
    CHECK(fault_us - over_since_us <= 102000);
    CHECK(off_after_fault);
    CHECK(fake_async(h.lines()) == std::vector<std::string>{"state FAULT TRACKING_ERROR"});
    FakeLine st = h.status();
    CHECK(st.fields["state"] == "FAULT");
    CHECK(st.fields["fault"] == "TRACKING_ERROR");
    CHECK(h.request("run").err("BAD_STATE"));

    // stop clears the fault to IDLE (the spec: motor off, not calibrated); a calibration makes it READY again.
    h.plant.jammed = false;
    h.on_tick = nullptr;
    std::vector<FakeLine> lines = h.send("stop");
    REQUIRE(lines.size() == 2);
    CHECK(lines[0].text == "state IDLE NONE");
    CHECK(lines[1].text == "ok stop");
    double phi_deg = h.plant.phi_rad / FAKE_DEG;
    h.run_ms(500);
    CHECK(h.out.duty_q14 == 0);
    CHECK(h.plant.phi_rad / FAKE_DEG == phi_deg);  // the motor stays off
    st = h.status();
    CHECK(st.fields["state"] == "IDLE");
    CHECK(st.fields["fault"] == "NONE");
    CHECK(st.fields["top_rad_s"] == "0");  // not calibrated
    CHECK(h.request("run").err("BAD_STATE"));
    REQUIRE(h.calibrate());
    CHECK(h.request("run").ok());
}

TEST_CASE("drive_app: calibrate straight from a tracking fault clears it and calibrates")
{
    DriveHarness h;
    calibrated(h);
    REQUIRE(h.request("set track_err_time_ms 50").ok());
    REQUIRE(h.request("run").ok());
    h.run_ms(2000);
    h.plant.jammed = true;
    REQUIRE(h.run_until(PROTO_STATE_FAULT, 2000));
    h.plant.jammed = false;
    h.lines();
    std::vector<FakeLine> lines = h.send("calibrate");
    REQUIRE(lines.size() == 2);
    CHECK(lines[1].text == "state CALIBRATING NONE");
    REQUIRE(h.run_until(PROTO_STATE_READY, 20000));
    h.run_ms(500);
    CHECK(fabs(h.plant.phi_rad / FAKE_DEG) <= 0.25);
}

// ---- telemetry ----------------------------------------------------------------------------------------------------

TEST_CASE("drive_app: telemetry at telemetry_hz in every state, with the angle, the reference, the duty and the state")
{
    DriveHarness h;
    calibrated(h);
    FakeLine r = h.request("telemetry 50");
    CHECK(r.text == "ok telemetry telemetry_hz=50");
    CHECK(h.request("telemetry 201").err("OUT_OF_RANGE"));
    CHECK(h.request("telemetry 2.5").err("BAD_ARG"));
    h.lines();
    h.run_ms(1000);
    std::vector<FakeLine> lines = h.lines();
    check_frames(lines);
    std::vector<uint32_t> t_ms;
    for (const FakeLine& l : lines) {
        REQUIRE(l.words.size() == 6);
        CHECK(l.words[0] == "tlm");
        CHECK(l.words[5] == "2");  // READY's code
        CHECK(abs(atoi(l.words[3].c_str())) <= 25);  // within 0.25 deg of the centre
        t_ms.push_back((uint32_t)atol(l.words[1].c_str()));
    }
    REQUIRE(t_ms.size() == 50);
    for (size_t i = 1; i < t_ms.size(); i++) {
        CHECK(t_ms[i] - t_ms[i - 1] == 20);
    }
    // Live: the rate changes while running (set telemetry_hz too); each sample is the tick's angle and reference.
    REQUIRE(h.request("run").ok());
    h.run_ms(1500);
    CHECK(h.request("set telemetry_hz 100").text == "ok set telemetry_hz=100");
    h.lines();
    int n = 0;
    h.on_tick = [&](const DriveTick& t) {
        for (const FakeLine& l : h.lines()) {
            REQUIRE(l.words.size() == 6);
            n++;
            CHECK(atol(l.words[1].c_str()) == t.t_us / 1000);
            CHECK(abs(atoi(l.words[2].c_str()) - (int)lround(ref_deg(h) * 100)) <= 1);
            CHECK(abs(atoi(l.words[3].c_str()) - (int)lround(h.app.phi_u / DRIVE_APP_UNITS_PER_RAD / FAKE_DEG * 100))
                  <= 1);
            CHECK(atoi(l.words[4].c_str()) == (int)lround(t.duty_q14 * 1000.0 / DRIVE_PID_DUTY_ONE));
            CHECK(l.words[5] == "3");
        }
    };
    h.run_ms(1000);
    CHECK(n == 100);
    h.on_tick = nullptr;
    REQUIRE(h.request("telemetry 0").ok());
    h.lines();
    h.run_ms(500);
    CHECK(h.lines().empty());
}
