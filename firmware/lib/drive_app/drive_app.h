// The tail drive's application: states, commands, calibration, gait and safety, with time and I/O passed in.
#ifndef DRIVE_APP_H
#define DRIVE_APP_H

#include <stddef.h>
#include <stdint.h>

#include "amp_loop.h"
#include "calib.h"
#include "drive_pid.h"
#include "drive_safety.h"
#include "param_table.h"
#include "proto_defs.h"
#include "proto_frame.h"
#include "proto_line.h"
#include "ref_sine.h"

// What the board must provide (defined in the board folder, or by a host test harness).
// Writes bytes to the serial link.
void drive_port_write(const char* data, size_t len);
// Writes the parameter image to non-volatile memory; true when it reads back equal.
bool drive_port_save(const uint8_t* image, size_t len);

// Rig constants the firmware is built for (reported by `id`).
#define DRIVE_APP_FW_VERSION "0.1.0"
#define DRIVE_APP_MOTOR_COUNTS_PER_REV 3200UL  // 64 counts x 50:1 at 4x decoding
#define DRIVE_APP_GEAR_MOTOR_TEETH 35
#ifndef DRIVE_APP_GEAR_TAIL_TEETH
#define DRIVE_APP_GEAR_TAIL_TEETH 95  // a build flag may change it (another gear set; the replay test's variant)
#endif
// Motor encoder counts per radian of tail angle, about 1382.4 (ref_sine_counts_per_tail_rad, at compile time).
static constexpr float DRIVE_APP_COUNTS_PER_RAD = (float)(DRIVE_APP_MOTOR_COUNTS_PER_REV * DRIVE_APP_GEAR_TAIL_TEETH)
                                              / (DRIVE_APP_GEAR_MOTOR_TEETH * 6.28318530718f);
// Motor current sense for the seized-motor check: Pololu #4753 stall current at 12 V, VNH5019 CS
// output 140 mV/A (Pololu VNH5019 carrier), read by the 10-bit ADC against AVCC = 5 V.
static constexpr float DRIVE_APP_STALL_CURRENT_A = 5.5f;
static constexpr float DRIVE_APP_CS_RAW_PER_A = 0.140f * 1024.0f / 5.0f;  // about 28.7 ADC counts per A
// The motor counts as stalled above half its stall current at the seek duty.
static constexpr float DRIVE_APP_SEIZED_FRACTION = 0.5f;

// The control path's position unit u: 1/16 motor count (the reference keeps sub-count resolution).
static const int32_t DRIVE_APP_UNITS_PER_COUNT = 16;
static constexpr float DRIVE_APP_UNITS_PER_RAD = DRIVE_APP_COUNTS_PER_RAD * DRIVE_APP_UNITS_PER_COUNT;
// The control period: drive_app_tick is called once per period, stamped with the tick's nominal time.
static const uint32_t DRIVE_APP_TICK_US = 1000;

// What the board applies after each control tick.
struct DriveOutput {
    int16_t duty_q14;  // signed motor duty, DRIVE_PID_DUTY_ONE = full forward
    bool run_line;     // RUN output to the logger
};

struct DriveApp {
    ProtoParamValues params;
    Calib calib;
    DrivePid pid;
    RefSine ref;
    DriveSafetyMonitor monitor;
    AmpLoop amp;              // the running gait's amplitude correction
    ProtoLine line;
    char line_buf[PROTO_LINE_MAX + 1];
    int32_t counts;           // encoder count at the last tick
    int32_t zero_counts;      // encoder count at the calibrated centre
    float half_span_deg;      // 0 until calibrated
    int32_t phi_u;            // last measured tail angle from the centre
    int32_t phi_ref_u;
    int16_t duty_q14;
    uint16_t current_q3;      // current-sense reading, low-passed over about 8 ticks, x 8
    uint32_t now_us;          // time of the last tick or byte
    uint32_t last_tick_us;
    uint32_t telemetry_last_us;
    uint32_t telemetry_period_us;  // from telemetry_hz; 0 = off
    const char* build_id;
    uint8_t state;            // ProtoState
    uint8_t fault;            // ProtoFault
    uint8_t params_status;    // ParamTableStatus of the image read at boot
    uint8_t calibrated;
};

// Loads the parameters from the boot image (defaults and a warning when blank or corrupt) and
// sends the boot message. build_id: a short string naming the build (e.g. a git commit).
void drive_app_init(DriveApp* app, const uint8_t* image, size_t len, uint32_t now_us, const char* build_id);

// One control tick (call every DRIVE_APP_TICK_US, with the tick's time) with the motor encoder position
// and the latest current-sense ADC reading (0..1023; 0 on a board without the sense); returns what to apply.
DriveOutput drive_app_tick(DriveApp* app, uint32_t now_us, int32_t encoder_counts, uint16_t current_raw);

// Work that must not delay a control step (the telemetry line): call after each batch of ticks.
void drive_app_poll(DriveApp* app);

// One received byte; complete lines are executed and answered through drive_port_write.
void drive_app_byte(DriveApp* app, uint8_t byte, uint32_t now_us);

// Bytes the board's receive buffer lost right after the last byte given to drive_app_byte (loss: as the receiver
// counted them): each line that lost bytes gets one `err OVERRUN` reply, now or at its end, and never runs.
void drive_app_gap(DriveApp* app, const ProtoLineLoss* loss);

#endif
