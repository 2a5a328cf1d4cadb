// The tail drive's application: one state machine over calibration, the sine gait and the safety checks.
#include "drive_app.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "fixed_point.h"
#include "proto_cmd.h"
#include "proto_msg.h"

static const float DRIVE_APP_RAD_PER_DEG = 0.017453293f;
static const float DRIVE_APP_DEG_PER_RAD = 57.29578f;

static_assert(CALIB_DUTY_ONE == DRIVE_PID_DUTY_ONE, "the calibration's duty is the controller's Q14");
// The seized-motor threshold per unit of seek duty in ADC counts, x 64 (a Q14 duty times it is x 2^20).
static constexpr uint32_t DRIVE_APP_SEIZED_RAW_Q6 =
    (uint32_t)(DRIVE_APP_SEIZED_FRACTION * DRIVE_APP_STALL_CURRENT_A * DRIVE_APP_CS_RAW_PER_A * 64.0f + 0.5f);

// The soft position limit: the reference's amplitude stays this far inside the calibrated stops (1.5 deg, in u).
static constexpr int32_t DRIVE_APP_SOFT_LIMIT_U = (int32_t)(1.5f * 0.017453293f * DRIVE_APP_UNITS_PER_RAD);

// The controller's gains and limits are a run of parameters in the same order.
static const size_t DRIVE_APP_PID_PARAMS_SIZE = offsetof(DrivePidConfig, d_filter_s);
static_assert(offsetof(DrivePidConfig, kp) == 0 && offsetof(DrivePidConfig, ki) == 4 && offsetof(DrivePidConfig, kd) == 8
                  && offsetof(DrivePidConfig, kv) == 12 && offsetof(DrivePidConfig, duty_max) == 16
                  && offsetof(DrivePidConfig, slew_per_s) == 20 && DRIVE_APP_PID_PARAMS_SIZE == 24,
              "DrivePidConfig starts with kp, ki, kd, kv, duty_max, slew_per_s");
static_assert(offsetof(ProtoParamValues, ki) - offsetof(ProtoParamValues, kp) == 4
                  && offsetof(ProtoParamValues, kd) - offsetof(ProtoParamValues, kp) == 8
                  && offsetof(ProtoParamValues, kv) - offsetof(ProtoParamValues, kp) == 12
                  && offsetof(ProtoParamValues, duty_max) - offsetof(ProtoParamValues, kp) == 16
                  && offsetof(ProtoParamValues, slew_per_s) - offsetof(ProtoParamValues, kp) == 20,
              "the drive spec lists kp, ki, kd, kv, duty_max, slew_per_s in a row");

// The calibration config for this drive train, in flash, checked at build time; calibrate reads it
// into place (no 60-byte copy) with calib_duty as the seek duty.
static constexpr CalibConfig DRIVE_APP_CALIB_CONFIG PROTO_ROM = calib_config_for(DRIVE_APP_COUNTS_PER_RAD);
static_assert(calib_config_ok(DRIVE_APP_CALIB_CONFIG), "the calibration defaults do not fit this drive train");

// ProtoPutFn writing straight to the serial port.
static void drive_app_put(void* ctx, const char* data, size_t len)
{
    (void)ctx;
    drive_port_write(data, len);
}

// Starts a line to the serial port: a reply (the request's seq) or an async message (PROTO_SEQ_ASYNC).
static void drive_app_begin(ProtoOut* out, int16_t seq)
{
    proto_out_begin(out, drive_app_put, 0, seq);
}

// The protocol's fault code for a calibration fault.
static uint8_t drive_app_calib_fault(uint8_t fault)
{
    switch (fault) {
    case CALIB_FAULT_ENCODER_DEAD:
    case CALIB_FAULT_WRONG_DIRECTION: return PROTO_FAULT_ENCODER_DISCONNECTED;
    case CALIB_FAULT_POS_STOP_TRAVEL:
    case CALIB_FAULT_POS_STOP_TIMEOUT: return PROTO_FAULT_STOP_NOT_FOUND_POS;
    case CALIB_FAULT_NEG_STOP_TRAVEL:
    case CALIB_FAULT_NEG_STOP_TIMEOUT: return PROTO_FAULT_STOP_NOT_FOUND_NEG;
    case CALIB_FAULT_SPAN_TOO_SMALL: return PROTO_FAULT_SPAN_TOO_SMALL;
    case CALIB_FAULT_SPAN_TOO_LARGE: return PROTO_FAULT_SPAN_TOO_LARGE;
    case CALIB_FAULT_CENTER_STALL: return PROTO_FAULT_STALL_DURING_RUN;
    case CALIB_FAULT_MOTOR_SEIZED: return PROTO_FAULT_MOTOR_SEIZED;
    default: return PROTO_FAULT_CENTER_NOT_REACHED;
    }
}

// Applies the parameters the running code caches: the controller gains (bumpless) and the telemetry period.
static void drive_app_params_changed(DriveApp* app)
{
    const ProtoParamValues* p = &app->params;
    DrivePidConfig cfg;
    memcpy(&cfg, &p->kp, DRIVE_APP_PID_PARAMS_SIZE);  // kp .. slew_per_s: the same six floats in both
    cfg.d_filter_s = DRIVE_PID_DEFAULT_D_FILTER_S;
    drive_pid_configure(&app->pid, &cfg);
    // telemetry_hz is a whole number in 0..200 (its spec type is int): the same as (uint32_t)(1e6f / hz).
    uint16_t hz = (uint16_t)p->telemetry_hz;
    app->telemetry_period_us = hz ? 1000000UL / hz : 0;
}

// Sends the async state message (the fault notice when the state is FAULT).
static void drive_app_send_state(DriveApp* app)
{
    ProtoOut out;
    ProtoMsgState msg = {app->state, app->fault};
    drive_app_begin(&out, PROTO_SEQ_ASYNC);
    proto_out_msg_state(&out, &msg);
    proto_out_end(&out);
}

static void drive_app_enter(DriveApp* app, uint8_t state, uint8_t fault)
{
    if (state == app->state && fault == app->fault) {
        return;
    }
    app->state = state;
    app->fault = fault;
    drive_app_send_state(app);
}

static void drive_app_fault(DriveApp* app, uint8_t fault)
{
    ref_sine_init(&app->ref);
    app->duty_q14 = 0;
    drive_app_enter(app, PROTO_STATE_FAULT, fault);
}

void drive_app_init(DriveApp* app, const uint8_t* image, size_t len, uint32_t now_us, const char* build_id)
{
    memset(app, 0, sizeof(*app));  // also the idle calibration, reference and monitor, and a zeroed controller
    app->params_status = param_table_decode(&app->params, image, len);
    app->build_id = build_id;
    app->now_us = app->last_tick_us = app->telemetry_last_us = now_us;
    app->state = PROTO_STATE_IDLE;
    calib_init(&app->calib);
    ref_sine_init(&app->ref);
    DrivePidConfig off = {0, 0, 0, 0, 0, 0, 0};
    drive_pid_init(&app->pid, &off, DRIVE_APP_UNITS_PER_RAD, DRIVE_APP_TICK_US);
    drive_app_params_changed(app);
    proto_line_init(&app->line, app->line_buf, PROTO_LINE_MAX);

    ProtoOut out;
    ProtoMsgBoot boot = {DRIVE_APP_FW_VERSION};
    drive_app_begin(&out, PROTO_SEQ_ASYNC);
    proto_out_msg_boot(&out, &boot);
    proto_out_end(&out);
    if (app->params_status != PARAM_TABLE_OK) {
        ProtoMsgWarn warn = {"defaults", param_table_status_name(app->params_status)};
        drive_app_begin(&out, PROTO_SEQ_ASYNC);
        proto_out_msg_warn(&out, &warn);
        proto_out_end(&out);
    }
}

// Tail angle in hundredths of a degree of a position in units u, for telemetry; one copy of its float calls.
__attribute__((noinline)) static int16_t drive_app_cdeg(int32_t u)
{
    return (int16_t)fixed_from_float((float)u * (100.0f * DRIVE_APP_DEG_PER_RAD / DRIVE_APP_UNITS_PER_RAD));
}

// Degrees of a position in units u (status replies, the calibrated span); one copy of its float calls.
__attribute__((noinline)) static float drive_app_deg(int32_t u)
{
    return (float)u * (DRIVE_APP_DEG_PER_RAD / DRIVE_APP_UNITS_PER_RAD);
}

// The tail's top speed (rad/s): the slower calibration seek's speed over its duty (calib.h); 0 until calibrated.
// Out of line (noinline): inlined into drive_app_tick, avr-gcc 5.4 -Os once reused a clobbered Z register here.
__attribute__((noinline)) static float drive_app_top_rad_s(const DriveApp* app)
{
    const Calib* c = &app->calib;
    if (!app->calibrated) {
        return 0.0f;
    }
    return (float)calib_seek_window_counts(c)
           * (1.0e6f * CALIB_DUTY_ONE / (CALIB_SPEED_WINDOW_US * DRIVE_APP_COUNTS_PER_RAD)) / (float)c->cfg.seek_duty_q14;
}

// The amplitude a run of amp_deg at freq_hz reaches (the governor; amp_deg when the motor can follow). Out of line
// (noinline): one copy for `run` and `status`.
__attribute__((noinline)) static float drive_app_amp_run_deg(const DriveApp* app)
{
    return drive_safety_amp_reach_deg(drive_app_top_rad_s(app), app->params.amp_deg, app->params.freq_hz);
}

// Telemetry at telemetry_hz; sent after the control step (drive_app_poll), never inside it.
static void drive_app_telemetry(DriveApp* app, uint32_t now_us)
{
    uint32_t period_us = app->telemetry_period_us;
    if (period_us == 0 || (uint32_t)(now_us - app->telemetry_last_us) < period_us) {
        return;
    }
    app->telemetry_last_us = now_us;
    ProtoMsgTlm msg;
    msg.t_ms = now_us / 1000UL;
    msg.phi_ref_cdeg = drive_app_cdeg(app->phi_ref_u);
    msg.phi_cdeg = drive_app_cdeg(app->phi_u);
    msg.duty_pm = (int16_t)(((int32_t)app->duty_q14 * 1000 + (DRIVE_PID_DUTY_ONE / 2)) >> 14);
    msg.state = app->state;
    ProtoOut out;
    drive_app_begin(&out, PROTO_SEQ_ASYNC);
    proto_out_msg_tlm(&out, &msg);
    proto_out_end(&out);
}

void drive_app_poll(DriveApp* app)
{
    drive_app_telemetry(app, app->last_tick_us);
}

// Out of line (noinline): inlined by LTO into its one caller it compiles larger on the AVR.
__attribute__((noinline)) DriveOutput drive_app_tick(DriveApp* app, uint32_t now_us, int32_t encoder_counts,
                                                     uint16_t current_raw)
{
    app->current_q3 = (uint16_t)(app->current_q3 - (app->current_q3 >> 3) + current_raw);
    app->last_tick_us = app->now_us = now_us;
    app->counts = encoder_counts;
    app->phi_u = (encoder_counts - app->zero_counts) * DRIVE_APP_UNITS_PER_COUNT;
    app->phi_ref_u = 0;
    int16_t duty = 0;
    uint8_t state = app->state;
    if (state == PROTO_STATE_CALIBRATING) {
        duty = calib_step(&app->calib, now_us, encoder_counts, (uint16_t)(app->current_q3 >> 3));
        if (app->calib.state == CALIB_DONE) {
            app->zero_counts = app->calib.center_counts;
            app->half_span_deg = drive_app_deg(app->calib.half_span_counts * DRIVE_APP_UNITS_PER_COUNT);
            app->calibrated = 1;
            app->phi_u = (encoder_counts - app->zero_counts) * DRIVE_APP_UNITS_PER_COUNT;
            drive_pid_reset(&app->pid, 0);
            duty = 0;
            drive_app_enter(app, PROTO_STATE_READY, PROTO_FAULT_NONE);
        } else if (app->calib.state == CALIB_FAULT) {
            drive_app_fault(app, drive_app_calib_fault(app->calib.fault));
            duty = 0;
        }
    } else if (state >= PROTO_STATE_READY && state <= PROTO_STATE_STOPPING) {
        RefSinePoint ref = ref_sine_update(&app->ref, now_us);
        app->phi_ref_u = ref.phi_u;
        duty = drive_pid_step(&app->pid, ref.phi_u, app->phi_u, ref.vel_u_s);
        if (state == PROTO_STATE_RUNNING && app->ref.state == REF_SINE_RUNNING
            && amp_loop_step(&app->amp, (int16_t)app->phi_u, app->ref.sin_q15,
                             ref_sine_period_start(&app->ref, DRIVE_APP_TICK_US))) {
            ref_sine_set_amp(&app->ref, app->amp.ref_u);
        }
        if (state != PROTO_STATE_READY
            && drive_safety_monitor_step(&app->monitor, now_us, ref.phi_u, app->phi_u) != DRIVE_SAFETY_FAULT_NONE) {
            drive_app_fault(app, PROTO_FAULT_TRACKING_ERROR);
            duty = 0;
        } else if (state == PROTO_STATE_STOPPING && !ref_sine_active(&app->ref)) {
            drive_app_enter(app, PROTO_STATE_READY, PROTO_FAULT_NONE);
        }
    }
    app->duty_q14 = duty;
    DriveOutput result = {duty, app->state == PROTO_STATE_RUNNING || app->state == PROTO_STATE_STOPPING};
    return result;
}

// `calibrate`: clears a fault and starts the stop search from here.
static void drive_app_calibrate(DriveApp* app)
{
    CalibConfig* cfg = &app->calib.cfg;
    proto_rom_read(cfg, &DRIVE_APP_CALIB_CONFIG, sizeof(*cfg));
    int16_t seek_q14 = (int16_t)fixed_from_float(app->params.calib_duty * CALIB_DUTY_ONE);
    cfg->seek_duty_q14 = seek_q14;
    cfg->seized_current_raw = (uint16_t)(((uint32_t)seek_q14 * DRIVE_APP_SEIZED_RAW_Q6) >> 20);
    ref_sine_init(&app->ref);
    app->calibrated = 0;
    app->half_span_deg = 0.0f;
    app->fault = PROTO_FAULT_NONE;
    if (calib_duty_ok(seek_q14)) {  // all the rest of calib_config_ok holds (static_assert above)
        calib_begin(&app->calib, app->now_us, app->counts);
        drive_app_enter(app, PROTO_STATE_CALIBRATING, PROTO_FAULT_NONE);
    } else {
        drive_app_fault(app, PROTO_FAULT_CENTER_NOT_REACHED);
    }
}

// `run`: the safety admission, then the ramp-in. Returns the refusal (DRIVE_SAFETY_ADMIT when started).
// Out of line (noinline): inlined by LTO into its one caller it compiles larger on the AVR.
__attribute__((noinline)) static uint8_t drive_app_run(DriveApp* app)
{
    const ProtoParamValues* p = &app->params;
    DriveSafetyLimits lim = {app->half_span_deg, p->amp_margin_deg, p->freq_max_hz};
    uint8_t refusal = drive_safety_admit(&lim, app->calibrated != 0, p->amp_deg, p->freq_hz);
    if (refusal == DRIVE_SAFETY_ADMIT) {
        drive_safety_monitor_init(&app->monitor,
                                  (int32_t)(p->track_err_limit_deg * (DRIVE_APP_RAD_PER_DEG * DRIVE_APP_UNITS_PER_RAD)),
                                  (uint32_t)p->track_err_time_ms * 1000UL);
        // The amplitude governor, then the amplitude loop toward it inside the soft position limit.
        float amp_deg = drive_app_amp_run_deg(app);
        // The parameter table's ranges are within ref_sine_begin's (2.5 Hz x 38 deg is 1.3e5 u/s).
        int32_t amp_u = fixed_from_float(amp_deg * (DRIVE_APP_RAD_PER_DEG * DRIVE_APP_UNITS_PER_RAD));
        ref_sine_begin(&app->ref, app->now_us, amp_u, p->freq_hz, p->beta_rad, p->ramp_s);
        amp_loop_start(&app->amp, (int16_t)amp_u,
                       (int16_t)(app->calib.half_span_counts * DRIVE_APP_UNITS_PER_COUNT - DRIVE_APP_SOFT_LIMIT_U));
        drive_app_enter(app, PROTO_STATE_RUNNING, PROTO_FAULT_NONE);
    }
    return refusal;
}

// `stop` always works: ramp out a gait, abort a calibration, clear a fault. The last two end in IDLE, not
// calibrated, with the motor off (the spec: a tracking fault may have cost counts, `calibrate` makes it READY).
static void drive_app_stop(DriveApp* app)
{
    switch (app->state) {
    case PROTO_STATE_RUNNING:
        ref_sine_stop(&app->ref, app->now_us);
        drive_app_enter(app, PROTO_STATE_STOPPING, PROTO_FAULT_NONE);
        break;
    case PROTO_STATE_CALIBRATING:
    case PROTO_STATE_FAULT:
        calib_abort(&app->calib);  // no effect after a fault
        app->duty_q14 = 0;
        app->calibrated = 0;
        drive_app_enter(app, PROTO_STATE_IDLE, PROTO_FAULT_NONE);
        break;
    default:
        break;
    }
}

// Executes one parsed, allowed request and writes its reply. The state messages of run and stop
// go out before the reply, that of calibrate after it.
// Out of line (noinline): inlined by LTO into its one caller it compiles larger on the AVR.
__attribute__((noinline)) static void drive_app_execute(DriveApp* app, const ProtoRequest* req)
{
    uint8_t cmd = req->cmd;
    uint8_t err = PROTO_ERR_OK;
    const char* message = 0;
    switch (cmd) {
    case PROTO_CMD_SET:
    case PROTO_CMD_TELEMETRY:
        if (param_table_set(&app->params, req->param, req->value) != PARAM_TABLE_SET_OK) {
            err = PROTO_ERR_OUT_OF_RANGE;
        } else {
            drive_app_params_changed(app);
        }
        break;
    case PROTO_CMD_SAVE: {
        uint8_t image[PARAM_TABLE_IMAGE_SIZE];
        size_t n = param_table_encode(&app->params, image, sizeof(image));
        if (n == 0 || !drive_port_save(image, n)) {
            err = PROTO_ERR_SAVE_FAILED;
        }
        break;
    }
    case PROTO_CMD_RUN: {
        uint8_t refusal = drive_app_run(app);
        if (refusal != DRIVE_SAFETY_ADMIT) {
            err = refusal == DRIVE_SAFETY_NOT_CALIBRATED ? PROTO_ERR_BAD_STATE : PROTO_ERR_OUT_OF_RANGE;
            message = drive_safety_refusal_name(refusal);
        }
        break;
    }
    case PROTO_CMD_STOP:
        drive_app_stop(app);
        break;
    default:
        break;
    }

    ProtoOut out;
    drive_app_begin(&out, req->seq);
    if (err != PROTO_ERR_OK) {
        proto_out_error(&out, err, message);
    } else if (cmd == PROTO_CMD_HELP) {
        proto_out_help(&out);
    } else if (cmd == PROTO_CMD_ID) {
        ProtoMsgId msg = {DRIVE_APP_FW_VERSION, app->build_id, DRIVE_APP_MOTOR_COUNTS_PER_REV,
                          DRIVE_APP_GEAR_MOTOR_TEETH, DRIVE_APP_GEAR_TAIL_TEETH};
        proto_out_msg_id(&out, &msg);
    } else if (cmd == PROTO_CMD_STATUS) {
        ProtoMsgStatus msg = {app->state, app->fault, (uint32_t)(app->now_us / 1000UL), drive_app_deg(app->phi_u),
                              drive_app_deg(app->phi_ref_u), (float)app->duty_q14 / DRIVE_PID_DUTY_ONE,
                              2.0f * app->half_span_deg, drive_app_top_rad_s(app), drive_app_amp_run_deg(app)};
        proto_out_msg_status(&out, &msg);
    } else {
        proto_out_ok(&out, cmd);
        if (cmd == PROTO_CMD_GET || cmd == PROTO_CMD_SET || cmd == PROTO_CMD_TELEMETRY) {
            for (uint8_t i = 0; i < PROTO_PARAM_COUNT; i++) {
                if (req->param == PROTO_PARAM_NONE || req->param == i) {
                    proto_out_param(&out, i, param_table_get(&app->params, i));
                }
            }
        }
    }
    proto_out_end(&out);
    if (cmd == PROTO_CMD_CALIBRATE) {
        drive_app_calibrate(app);
    }
}

// Answers one complete line: runs it, or writes its error. event: what ended it (proto_line_push), or
// PROTO_LINE_LOST for a line that lost bytes (with nothing in the buffer for one that was lost whole).
// Out of line (noinline): inlined by LTO into its one caller it compiles larger on the AVR.
__attribute__((noinline)) static void drive_app_line(DriveApp* app, uint8_t event)
{
    ProtoRequest req;
    uint8_t err = proto_request_parse(&req, app->line.buf, app->line.len, event != PROTO_LINE_READY);
    if (event == PROTO_LINE_LOST) {
        err = PROTO_ERR_OVERRUN;  // the parse only read the seq of what came
    }
    if (err == PROTO_ERR_OK && proto_request_allowed(&req, app->state)) {
        drive_app_execute(app, &req);
        return;
    }
    ProtoOut out;
    drive_app_begin(&out, req.seq);
    if (err != PROTO_ERR_OK) {
        proto_out_request_error(&out, &req, err);
    } else {
        proto_out_state_error(&out, &req, app->state);
    }
    proto_out_end(&out);
}

void drive_app_byte(DriveApp* app, uint8_t byte, uint32_t now_us)
{
    app->now_us = now_us;
    uint8_t event = proto_line_push(&app->line, byte);
    if (event != PROTO_LINE_NONE) {
        drive_app_line(app, event);
    }
}

void drive_app_gap(DriveApp* app, const ProtoLineLoss* loss)
{
    for (uint16_t lines = proto_line_gap(&app->line, loss); lines > 0; lines--) {
        drive_app_line(app, PROTO_LINE_LOST);
        app->line.len = 0;  // the lines after the first were lost whole: nothing of them came
    }
}
