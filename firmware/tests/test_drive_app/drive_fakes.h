// Host test helpers for drive_app: the board's ports as fakes, a geared DC motor turning the tail between two hard
// stops (with its encoder and current sense), and a harness that plays the board's main loop and the host.
#ifndef DRIVE_FAKES_H
#define DRIVE_FAKES_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#include <functional>
#include <string>
#include <vector>

#include "../line_fakes.h"
#include "drive_app.h"

// What the fake ports saw and hold; one instance, defined by the test file that defines the ports.
struct DriveFakePorts {
    std::string out;               // what the link sent and no test has taken yet
    std::vector<uint8_t> eeprom;   // the last image saved
    int saves = 0;
    bool save_ok = true;           // false: the EEPROM does not read back what was written
};
extern DriveFakePorts fake;

static const double FAKE_DEG = 3.14159265358979323846 / 180.0;

// The reference rig's tail drive in the simplest terms that still have what the firmware checks: a DC motor (speed
// toward top_rad_s x the duty less a friction share, with a mechanical time constant), geared to the tail between two
// hard stops; the motor encoder (DRIVE_APP_COUNTS_PER_RAD at the tail, from an arbitrary zero); the VNH5019 current
// sense (the armature current grows with the duty less the back-EMF's share: the stall current at full duty and
// rest). Angles and speeds are the tail's.
struct TailPlant {
    double phi_rad = 0.0;
    double w_rad_s = 0.0;
    double pos_stop_rad = 40.0 * FAKE_DEG;
    double neg_stop_rad = -40.0 * FAKE_DEG;
    bool has_pos_stop = true;
    bool has_neg_stop = true;
    double top_rad_s = 7.7;        // no-load speed at full duty (Pololu #4753 at 12 V through 50:1 and 35:95)
    double friction_duty = 0.05;   // duty the friction takes
    double tau_s = 0.02;           // mechanical time constant
    double stall_current_a = 5.5;
    double cs_raw_per_a = 0.140 * 1024.0 / 5.0;  // 140 mV/A into the 10-bit ADC at AVCC = 5 V
    int32_t zero_counts = 5000;    // the encoder's count at phi = 0 (where the board happened to power up)
    bool current_sense = true;     // false: the board reads 0 (no sense fitted)
    bool encoder_dead = false;     // counts never change
    bool encoder_reversed = false; // counts run against the duty
    bool seized = false;           // the motor cannot turn
    bool jammed = false;           // the tail is held where it is (a hand, an obstacle)
    double duty = 0.0;             // the duty applied over the last step

    int32_t counts() const
    {
        if (encoder_dead) {
            return zero_counts;
        }
        double c = phi_rad * DRIVE_APP_COUNTS_PER_RAD;
        return zero_counts + (int32_t)lround(encoder_reversed ? -c : c);
    }

    // The ADC reading of the current over the last step.
    uint16_t current_raw() const
    {
        if (!current_sense) {
            return 0;
        }
        double raw = fabs(duty - w_rad_s / top_rad_s) * stall_current_a * cs_raw_per_a;
        return (uint16_t)(raw > 1023.0 ? 1023.0 : raw + 0.5);
    }

    // dt_s at the given duty (-1..1), in 100 us substeps.
    void step(double duty_now, double dt_s)
    {
        duty = duty_now;
        int n = (int)lround(dt_s / 1e-4);
        for (int k = 0; k < n; k++) {
            substep(1e-4);
        }
    }

    void substep(double dt_s)
    {
        if (seized || jammed) {
            w_rad_s = 0.0;
            return;
        }
        double target = 0.0;
        if (w_rad_s != 0.0 || fabs(duty) > friction_duty) {
            double dir = w_rad_s != 0.0 ? w_rad_s : duty;
            target = top_rad_s * (duty - (dir > 0 ? friction_duty : -friction_duty));
        }
        double w = w_rad_s + (target - w_rad_s) * dt_s / tau_s;
        if (fabs(duty) <= friction_duty && w * w_rad_s <= 0.0) {
            w = 0.0;  // friction stops the tail; it does not turn it back
        }
        w_rad_s = w;
        phi_rad += w_rad_s * dt_s;
        if (has_pos_stop && phi_rad >= pos_stop_rad) {
            phi_rad = pos_stop_rad;
            w_rad_s = w_rad_s > 0.0 ? 0.0 : w_rad_s;
        }
        if (has_neg_stop && phi_rad <= neg_stop_rad) {
            phi_rad = neg_stop_rad;
            w_rad_s = w_rad_s < 0.0 ? 0.0 : w_rad_s;
        }
    }
};

// What one control tick did, for a test's per-tick check.
struct DriveTick {
    uint32_t t_us;
    int16_t duty_q14;
    bool run_line;
    double phi_deg;  // the plant's tail angle after the tick's duty
};

// The tail's swing over some ticks: its extremes, half their difference and their middle, in degrees.
struct FakeSwing {
    double max_deg = -1e9;
    double min_deg = 1e9;
    void add(double deg)
    {
        max_deg = deg > max_deg ? deg : max_deg;
        min_deg = deg < min_deg ? deg : min_deg;
    }
    double amp_deg() const { return (max_deg - min_deg) / 2.0; }
    double mid_deg() const { return (max_deg + min_deg) / 2.0; }
};

// The rig: the app, the plant and time, stepped as redboard_drive/main.cpp's loop steps them.
struct DriveHarness {
    static const uint32_t HOST_FIRST_BYTE_US = 2000;
    DriveApp app;
    TailPlant plant;
    uint32_t now_us = 0;     // the last tick's time
    int seq = 0;
    DriveOutput out = {0, false};  // what the board applies now
    std::function<void(const DriveTick&)> on_tick;  // called after every tick when set

    explicit DriveHarness(const std::vector<uint8_t>& image = std::vector<uint8_t>(PARAM_TABLE_IMAGE_SIZE, 0xFF))
    {
        fake = DriveFakePorts();
        drive_app_init(&app, image.data(), image.size(), now_us, "test");
    }
    DriveHarness(const DriveHarness&) = delete;
    DriveHarness& operator=(const DriveHarness&) = delete;

    // ms control ticks: each reads the encoder and the current sense, and its duty drives the plant for 1 ms; then
    // the main loop's poll.
    void run_ms(uint32_t ms)
    {
        for (uint32_t i = 0; i < ms; i++) {
            now_us += DRIVE_APP_TICK_US;
            out = drive_app_tick(&app, now_us, plant.counts(), plant.current_raw());
            plant.step((double)out.duty_q14 / DRIVE_PID_DUTY_ONE, DRIVE_APP_TICK_US * 1e-6);
            drive_app_poll(&app);
            if (on_tick) {
                on_tick(DriveTick{now_us, out.duty_q14, out.run_line, plant.phi_rad / FAKE_DEG});
            }
        }
    }

    // ms ticks (as run_ms, on_tick still called) and the tail's swing over them.
    FakeSwing swing_ms(uint32_t ms)
    {
        FakeSwing swing;
        std::function<void(const DriveTick&)> keep = on_tick;
        on_tick = [&](const DriveTick& t) {
            swing.add(t.phi_deg);
            if (keep) {
                keep(t);
            }
        };
        run_ms(ms);
        on_tick = keep;
        return swing;
    }

    // Ticks until the app is in state (true) or max_ms have passed (false).
    bool run_until(uint8_t state, uint32_t max_ms)
    {
        for (uint32_t i = 0; i < max_ms; i++) {
            if (app.state == state) {
                return true;
            }
            run_ms(1);
        }
        return app.state == state;
    }

    // Bytes arriving between two ticks, each stamped as the board stamps them. The first request comes after the
    // host has read the boot message (2 ms at the least at 25,000 bytes/s): the board has ticked by then.
    void type_raw(const std::string& bytes)
    {
        if (now_us < HOST_FIRST_BYTE_US) {
            run_ms((HOST_FIRST_BYTE_US - now_us) / DRIVE_APP_TICK_US);
        }
        for (char c : bytes) {
            drive_app_byte(&app, (uint8_t)c, now_us + 200);
        }
    }

    // Sends one framed request and returns every line that came back (async messages, the reply), in order.
    std::vector<FakeLine> send(const std::string& text)
    {
        seq = (seq + 1) & 0xFF;
        type_raw(fake_request(seq, text));
        return lines();
    }

    // The reply to one framed request (its seq), async messages left out; an empty line when none came.
    FakeLine request(const std::string& text)
    {
        for (const FakeLine& l : send(text)) {
            if (l.seq == seq) {
                return l;
            }
        }
        return FakeLine();
    }

    // Takes every complete line the link sent.
    std::vector<FakeLine> lines()
    {
        std::vector<FakeLine> result;
        size_t nl;
        while ((nl = fake.out.find('\n')) != std::string::npos) {
            result.push_back(fake_line(fake.out.substr(0, nl)));
            fake.out.erase(0, nl + 1);
        }
        return result;
    }

    // The status reply's fields.
    FakeLine status() { return request("status"); }

    // The defaults' calibration from where the tail rests: true when it reached READY within 20 s.
    bool calibrate()
    {
        if (!request("calibrate").ok()) {
            return false;
        }
        return run_until(PROTO_STATE_READY, 20000);
    }
};

// The async lines among lines, as their text ("state READY NONE").
static inline std::vector<std::string> fake_async(const std::vector<FakeLine>& lines)
{
    std::vector<std::string> texts;
    for (const FakeLine& l : lines) {
        if (l.seq == PROTO_SEQ_ASYNC) {
            texts.push_back(l.text);
        }
    }
    return texts;
}

#endif
