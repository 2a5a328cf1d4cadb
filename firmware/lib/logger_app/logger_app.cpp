// The logger's application: one state machine over the log (start, sampling, the card writer, stop, faults) and the
// commands of firmware/protocol/logger_protocol.toml.
#include "logger_app.h"

#include <string.h>

#include "logfmt_header.h"
#include "proto_cmd.h"
#include "proto_crc16.h"
#include "proto_msg.h"
#include "proto_text.h"

// LSM9DS1 status registers (DocID025715, register mapping): STATUS_REG of the AG die (XLDA bit 0, GDA bit 1) just
// before OUT_X_L_G, and STATUS_REG_M (ZYXDA bit 3) just before OUT_X_L_M, so each burst reads its status too.
static const uint8_t LOGGER_LSM9DS1_REG_STATUS_REG = 0x17;
static const uint8_t LOGGER_LSM9DS1_STATUS_XG_NEW = 0x03;
static const uint8_t LOGGER_LSM9DS1_REG_STATUS_REG_M = 0x27;
static const uint8_t LOGGER_LSM9DS1_STATUS_M_NEW = 0x08;
static const uint8_t LOGGER_IMU_BYTES = 20;  // status + gyro (7), accel (6), status + mag (7)
static const uint8_t LOGGER_JOINT_BYTES = 3;  // STATUS, RAW ANGLE high, low (0x0B..0x0D)
static const uint8_t LOGGER_AG_ADDR[2] = {LSM9DS1_AG_ADDR_HIGH, LSM9DS1_AG_ADDR_LOW};  // head, tail
static const uint8_t LOGGER_M_ADDR[2] = {LSM9DS1_M_ADDR_HIGH, LSM9DS1_M_ADDR_LOW};
static_assert(LOGGER_JOINT_BYTES + 2 * LOGGER_IMU_BYTES <= LOGGER_SAMPLE_DATA_MAX, "a sample holds every read");

// IMU ranges: +-4 g, 2000 dps (the tail turns at up to about 470 deg/s at 35 deg, 2 Hz), +-4 gauss at 80 Hz.
static const uint8_t LOGGER_ACCEL_RANGE = LSM9DS1_ACCEL_4G;
static const uint8_t LOGGER_GYRO_RANGE = LSM9DS1_GYRO_2000DPS;
static const uint8_t LOGGER_MAG_RANGE = LSM9DS1_MAG_4GAUSS;

static const uint32_t LOGGER_BLOCKS_PER_MIB = 2048;
static const uint32_t LOGGER_LOG_NUMBER_MAX = 99999;  // LOGnnnnn.BIN

// The block after the ring: the file system's buffer, the header and the trailer being written, read scratch.
static uint8_t* logger_io_block(LoggerApp* app)
{
    return app->mem + (size_t)LOGGER_APP_RING_BLOCKS * LOGFMT_BLOCK_SIZE;
}

// ProtoPutFn writing straight to the serial port.
static void logger_put(void* ctx, const char* data, size_t len)
{
    (void)ctx;
    logger_port_write(data, len);
}

static void logger_begin(ProtoOut* out, int16_t seq)
{
    proto_out_begin(out, logger_put, 0, seq);
}

// A whole error reply: "err NAME" and a message (for humans; hosts read NAME): the given one, else the error's own.
static void logger_reply_error(int16_t seq, uint8_t err, const char* message)
{
    ProtoOut out;
    logger_begin(&out, seq);
    proto_out_error(&out, err, message);
    if (message == NULL) {
        switch (err) {
        case PROTO_ERR_NO_CARD: PROTO_OUT_LIT(&out, " no card, or no FAT32 volume on it"); break;
        case PROTO_ERR_CARD_ERROR: PROTO_OUT_LIT(&out, " the card refused a read or a write"); break;
        case PROTO_ERR_CARD_FULL: PROTO_OUT_LIT(&out, " no room for a log of file_mb"); break;
        case PROTO_ERR_NO_FILE: PROTO_OUT_LIT(&out, " no such log"); break;
        case PROTO_ERR_OUT_OF_RANGE: PROTO_OUT_LIT(&out, " out of range"); break;
        case PROTO_ERR_SAVE_FAILED: PROTO_OUT_LIT(&out, " the EEPROM did not read back"); break;
        default: break;
        }
    }
    proto_out_end(&out);
}

// n upper-case hex digits of v, NUL-terminated.
static void logger_hex(char* dst, uint32_t v, uint8_t n)
{
    for (uint8_t i = 0; i < n; i++) {
        uint8_t d = (uint8_t)((v >> (4 * (n - 1 - i))) & 0x0F);
        dst[i] = (char)(d < 10 ? '0' + d : 'A' + d - 10);
    }
    dst[n] = '\0';
}

const char* logger_app_health_name(uint8_t health)
{
    switch (health) {
    case LOGGER_OK: return "ok";
    case LOGGER_ABSENT: return "absent";
    case LOGGER_NOMAGNET: return "nomagnet";
    case LOGGER_UNSET: return "unset";
    default: return "error";
    }
}

// The health a driver's status means.
static uint8_t logger_health_of(uint8_t st)
{
    switch (st) {
    case SENSOR_OK: return LOGGER_OK;
    case SENSOR_ERR_NACK: return LOGGER_ABSENT;
    case SENSOR_ERR_NO_MAGNET: return LOGGER_NOMAGNET;
    case SENSOR_ERR_TIME_INVALID: return LOGGER_UNSET;
    default: return LOGGER_ERROR;
    }
}

// The async state message (with state FAULT, the fault notice).
static void logger_send_state(LoggerApp* app)
{
    ProtoOut out;
    ProtoMsgState msg = {app->state, app->fault};
    logger_begin(&out, PROTO_SEQ_ASYNC);
    proto_out_msg_state(&out, &msg);
    proto_out_end(&out);
}

// A state change, announced.
static void logger_enter(LoggerApp* app, uint8_t state, uint8_t fault)
{
    if (state == app->state && fault == app->fault) {
        return;
    }
    app->state = state;
    app->fault = fault;
    logger_send_state(app);
}

// Keeps t_ms from now_us; a time that steps back (a stale reading) is ignored.
static void logger_clock(LoggerApp* app, uint32_t now_us)
{
    app->now_us = now_us;
    while ((int32_t)(now_us - app->ms_us) >= 1000) {
        app->ms_us += 1000u;
        app->ms++;
    }
}

// ---- the card ---------------------------------------------------------------------------------------------------

static uint8_t logger_dev_read(void* ctx, uint32_t block, uint8_t* buf)
{
    return sd_spi_read_block(&static_cast<LoggerApp*>(ctx)->sd, block, buf);
}

static uint8_t logger_dev_write(void* ctx, uint32_t block, const uint8_t* buf)
{
    return sd_spi_write_block(&static_cast<LoggerApp*>(ctx)->sd, block, buf);
}

// The protocol error of a failed fat32 call; an I/O error also marks the card for a fresh init.
static uint8_t logger_fat_error(LoggerApp* app, uint8_t st)
{
    switch (st) {
    case FAT32_OK: return PROTO_ERR_OK;
    case FAT32_ERR_NOT_FOUND:
    case FAT32_ERR_NAME: return PROTO_ERR_NO_FILE;
    case FAT32_ERR_FULL:
    case FAT32_ERR_FRAGMENTED:
    case FAT32_ERR_DIR_FULL: return PROTO_ERR_CARD_FULL;
    case FAT32_ERR_NO_VOLUME:
    case FAT32_ERR_BAD_BPB:
    case FAT32_ERR_NOT_FAT32:
    case FAT32_ERR_NOT_MOUNTED: return PROTO_ERR_NO_CARD;
    case FAT32_ERR_IO:
        app->card = app->fs.io_status == SD_SPI_ERR_TIMEOUT ? LOGGER_ABSENT : LOGGER_ERROR;
        return PROTO_ERR_CARD_ERROR;
    default: return PROTO_ERR_CARD_ERROR;
    }
}

// free_mb from the volume's free clusters.
static void logger_update_free(LoggerApp* app)
{
    uint32_t clusters = 0;
    app->free_mb = 0;
    if (fat32_free_clusters(&app->fs, &clusters) == FAT32_OK && app->fs.cluster_shift <= 11) {
        app->free_mb = clusters >> (11 - app->fs.cluster_shift);  // 2048 blocks per MiB
    }
}

// Initialises and mounts the card unless it is mounted and fresh is false (a card swapped since would go unseen:
// the commands that write, and a listing's first request, mount afresh). PROTO_ERR_OK or the error to answer.
static uint8_t logger_card(LoggerApp* app, bool fresh)
{
    if (app->card == LOGGER_OK && !fresh) {
        return PROTO_ERR_OK;
    }
    app->free_mb = 0;
    uint8_t st = sd_spi_init(&app->sd, app->buses->sd);
    if (st != SD_SPI_OK) {
        app->card = st == SD_SPI_ERR_TIMEOUT ? LOGGER_ABSENT : LOGGER_ERROR;
        return PROTO_ERR_NO_CARD;
    }
    app->dev.read = logger_dev_read;
    app->dev.write = logger_dev_write;
    app->dev.ctx = app;
    app->card = LOGGER_ERROR;  // until mounted: a card without a FAT32 volume, or one that stops answering
    app->dl.file.name[0] = '\0';  // another mount: the download's file and mapping are stale
    app->dl.run.block_count = 0;
    st = fat32_mount(&app->fs, &app->dev, logger_io_block(app));
    if (st != FAT32_OK) {
        return logger_fat_error(app, st);
    }
    app->card = LOGGER_OK;
    logger_update_free(app);
    return PROTO_ERR_OK;
}

// "LOGnnnnn.BIN" (case as fat32 gives it: upper) and its number.
static bool logger_log_number(const char* name, uint32_t* number)
{
    if (strlen(name) != 12 || memcmp(name, "LOG", 3) != 0 || memcmp(name + 8, ".BIN", 4) != 0) {
        return false;
    }
    uint32_t n = 0;
    for (uint8_t i = 3; i < 8; i++) {
        if (name[i] < '0' || name[i] > '9') {
            return false;
        }
        n = n * 10u + (uint32_t)(name[i] - '0');
    }
    *number = n;
    return true;
}

// Walks the root folder's logs: their count, the highest number, and the one at position `want` (if any).
static uint8_t logger_scan(LoggerApp* app, uint16_t want, Fat32File* found, uint16_t* count, uint32_t* highest)
{
    Fat32DirCursor cur;
    Fat32File f;
    *count = 0;
    *highest = 0;
    fat32_dir_begin(&app->fs, &cur);
    for (;;) {
        uint8_t st = fat32_dir_next(&app->fs, &cur, &f);
        if (st == FAT32_END) {
            return PROTO_ERR_OK;
        }
        if (st != FAT32_OK) {
            return logger_fat_error(app, st);
        }
        uint32_t number;
        if (!logger_log_number(f.name, &number)) {
            continue;
        }
        if (*count == want && found) {
            *found = f;
        }
        if (*count < 0xFFFF) {
            (*count)++;
        }
        if (number > *highest) {
            *highest = number;
        }
    }
}

// The absolute card block of a file's block `index`, following its cluster chain run by run.
static uint8_t logger_file_block(LoggerApp* app, const Fat32File* f, uint32_t index, uint32_t* block)
{
    uint32_t cluster = f->first_cluster;
    while (cluster != 0) {
        Fat32Extent e;
        uint8_t st = fat32_extent(&app->fs, cluster, 0xFFFFFFFFUL, &e);
        if (st != FAT32_OK) {
            return logger_fat_error(app, st);
        }
        if (index < e.block_count) {
            *block = e.first_block + index;
            return PROTO_ERR_OK;
        }
        index -= e.block_count;
        cluster = e.next_cluster;
    }
    return PROTO_ERR_CARD_ERROR;  // the chain ends before the size says
}

// Reads one block of the card; PROTO_ERR_OK or CARD_ERROR (a card that stopped answering is marked absent).
static uint8_t logger_read_block(LoggerApp* app, uint32_t block, uint8_t* buf)
{
    uint8_t st = sd_spi_read_block(&app->sd, block, buf);
    if (st == SD_SPI_OK) {
        return PROTO_ERR_OK;
    }
    app->card = st == SD_SPI_ERR_TIMEOUT ? LOGGER_ABSENT : LOGGER_ERROR;
    return PROTO_ERR_CARD_ERROR;
}

// Sends one block of the open write session, waiting (bounded by sd_spi's busy timeout) while the card is busy.
static uint8_t logger_write_wait(LoggerApp* app, const uint8_t* block)
{
    uint8_t st;
    do {
        st = sd_spi_write_next(&app->sd, block);
    } while (st == SD_SPI_BUSY);
    return st;
}

// FAT date and time of the RTC, or 2000-01-01 00:00 when it has none.
static uint32_t logger_datetime(const Pcf8523DateTime* t, bool valid)
{
    return valid ? fat32_datetime(t->year, t->month, t->day, t->hour, t->minute, t->second)
                 : fat32_datetime(2000, 1, 1, 0, 0, 0);
}

// The RTC's time: true when it is valid (set since it last lost power). A clock that answers with an impossible date
// has not been set either (unset, with t zeroed).
static bool logger_rtc_now(LoggerApp* app, Pcf8523DateTime* t)
{
    memset(t, 0, sizeof(*t));
    uint8_t st = pcf8523_read_time(&app->rtc, t);
    if (st == SENSOR_ERR_STATE) {
        pcf8523_init(&app->rtc, app->buses->i2c);
        st = pcf8523_read_time(&app->rtc, t);
    }
    if (st == SENSOR_ERR_DATA) {
        memset(t, 0, sizeof(*t));
        st = SENSOR_ERR_TIME_INVALID;
    }
    app->health[LOGGER_PART_RTC] = logger_health_of(st);
    return st == SENSOR_OK;
}

// ---- sensors ----------------------------------------------------------------------------------------------------

// The LSM9DS1 configuration for the IMU read rate sample_hz / imu_div: the lowest output rate at or above it.
static Lsm9ds1Config logger_imu_config(const ProtoParamValues* p)
{
    Lsm9ds1Config cfg = lsm9ds1_default_config();
    float rate_hz = p->sample_hz / p->imu_div;
    cfg.ag_odr = rate_hz <= 59.5f ? LSM9DS1_AG_ODR_59_5HZ
                 : rate_hz <= 119.0f ? LSM9DS1_AG_ODR_119HZ
                 : rate_hz <= 238.0f ? LSM9DS1_AG_ODR_238HZ
                 : rate_hz <= 476.0f ? LSM9DS1_AG_ODR_476HZ
                                     : LSM9DS1_AG_ODR_952HZ;
    cfg.accel_range = LOGGER_ACCEL_RANGE;
    cfg.gyro_range = LOGGER_GYRO_RANGE;
    cfg.mag_range = LOGGER_MAG_RANGE;
    return cfg;
}

// Identity of every sensor and the IMUs' configuration; health as found.
static void logger_probe_sensors(LoggerApp* app)
{
    const SensorBus* bus = app->buses->i2c;
    app->health[LOGGER_PART_JOINT] = logger_health_of(as5600_init(&app->joint, bus));
    Lsm9ds1Config cfg = logger_imu_config(&app->params);
    for (uint8_t k = 0; k < 2; k++) {
        uint8_t st = lsm9ds1_init(&app->imu[k], bus, LOGGER_AG_ADDR[k], LOGGER_M_ADDR[k]);
        if (st == SENSOR_OK) {
            st = lsm9ds1_configure(&app->imu[k], &cfg);
        }
        app->health[LOGGER_PART_IMU_HEAD + k] = logger_health_of(st);
    }
    app->health[LOGGER_PART_RTC] = logger_health_of(pcf8523_init(&app->rtc, bus));
}

// The sampler's reads for the parts that answered: the joint on every tick, each IMU on every imu_div-th.
static void logger_plan(LoggerApp* app, LoggerPlan* plan)
{
    memset(plan, 0, sizeof(*plan));
    plan->sample_hz = (uint16_t)app->params.sample_hz;
    plan->imu_div = (uint8_t)app->params.imu_div;
    app->in_plan = 0;
    uint8_t n = 0;
    uint8_t h = app->health[LOGGER_PART_JOINT];
    if (h == LOGGER_OK || h == LOGGER_NOMAGNET) {
        plan->xfer[n++] = {AS5600_I2C_ADDR, AS5600_REG_STATUS, LOGGER_JOINT_BYTES, 0};
        app->in_plan |= 1u << LOGGER_PART_JOINT;
    }
    plan->n_every = n;
    for (uint8_t k = 0; k < 2; k++) {
        if (app->health[LOGGER_PART_IMU_HEAD + k] != LOGGER_OK) {
            continue;
        }
        uint8_t at = (uint8_t)(LOGGER_JOINT_BYTES + k * LOGGER_IMU_BYTES);
        plan->xfer[n++] = {LOGGER_AG_ADDR[k], LOGGER_LSM9DS1_REG_STATUS_REG, 7, at};
        plan->xfer[n++] = {LOGGER_AG_ADDR[k], LSM9DS1_REG_OUT_X_L_XL, 6, (uint8_t)(at + 7)};
        plan->xfer[n++] = {LOGGER_M_ADDR[k], (uint8_t)(LOGGER_LSM9DS1_REG_STATUS_REG_M | LSM9DS1_M_AUTO_INCREMENT), 7,
                           (uint8_t)(at + 13)};
        app->in_plan |= (uint8_t)(1u << (LOGGER_PART_IMU_HEAD + k));
    }
    plan->n_total = n;
}

// ---- samples into records ---------------------------------------------------------------------------------------

static void logger_event(LoggerApp* app, uint32_t t_us, uint8_t kind, uint8_t code, int32_t value)
{
    LogfmtEvent ev;
    ev.t_us = t_us;
    ev.kind = kind;
    ev.code = code;
    ev.value = value;
    logger_ring_append(&app->ring, LOGFMT_STREAM_EVENT, &ev, sizeof(ev));
}

// A part's health from a sampling read; an error event when it turns bad.
static void logger_sampled_health(LoggerApp* app, uint8_t part, uint8_t health, uint32_t t_us, uint8_t st)
{
    static const uint8_t CODES[3] = {LOGFMT_CODE_JOINT, LOGFMT_CODE_IMU_HEAD, LOGFMT_CODE_IMU_TAIL};
    uint8_t was = app->health[part];
    app->health[part] = health;
    if (health != was && (health == LOGGER_ERROR || health == LOGGER_ABSENT)) {
        logger_event(app, t_us, LOGFMT_EVENT_ERROR, CODES[part], st);
    }
}

static int16_t logger_le16(const uint8_t* p)
{
    return (int16_t)(uint16_t)(p[0] | (uint16_t)p[1] << 8);
}

// IMU k's record from its three reads (read k_first .. k_first + 2 of the sample); failed parts repeat the last
// good values and set read_err.
static void logger_imu_record(LoggerApp* app, const LoggerSample* s, uint8_t k, uint8_t x, LogfmtImu* rec)
{
    const uint8_t* d = s->data + LOGGER_JOINT_BYTES + k * LOGGER_IMU_BYTES;
    LogfmtImu* last = &app->imu_last[k];
    uint8_t flags = 0;
    uint8_t bad = SENSOR_OK;
    if (s->status[x] == SENSOR_OK) {
        last->gyro_x_raw = logger_le16(d + 1);
        last->gyro_y_raw = logger_le16(d + 3);
        last->gyro_z_raw = logger_le16(d + 5);
        if (d[0] & LOGGER_LSM9DS1_STATUS_XG_NEW) {
            flags |= LOGFMT_IMU_XG_NEW;
        }
    } else {
        bad = s->status[x];
    }
    if (s->status[x + 1] == SENSOR_OK) {
        last->accel_x_raw = logger_le16(d + 7);
        last->accel_y_raw = logger_le16(d + 9);
        last->accel_z_raw = logger_le16(d + 11);
    } else {
        bad = s->status[x + 1];
        flags &= (uint8_t)~LOGFMT_IMU_XG_NEW;
    }
    if (s->status[x + 2] == SENSOR_OK) {
        last->mag_x_raw = logger_le16(d + 14);
        last->mag_y_raw = logger_le16(d + 16);
        last->mag_z_raw = logger_le16(d + 18);
        if (d[13] & LOGGER_LSM9DS1_STATUS_M_NEW) {
            flags |= LOGFMT_IMU_MAG_NEW;
        }
    } else {
        bad = s->status[x + 2];
    }
    if (bad != SENSOR_OK) {
        flags |= LOGFMT_IMU_READ_ERR;
    }
    *rec = *last;
    rec->t_us = s->t_us + (s->status[x] == LOGGER_XFER_SKIPPED ? 0u : s->dt_us[x]);
    rec->flags = flags;
    uint8_t health = app->health[LOGGER_PART_IMU_HEAD + k];  // a skipped read says nothing new
    if (bad == SENSOR_OK) {
        health = LOGGER_OK;
    } else if (bad != LOGGER_XFER_SKIPPED) {
        health = logger_health_of(bad);
    }
    logger_sampled_health(app, (uint8_t)(LOGGER_PART_IMU_HEAD + k), health, rec->t_us, bad);
}

// One tick into the log: the enc record, then the IMU records on an IMU tick.
static void logger_take_sample(LoggerApp* app, const LoggerSample* s)
{
    if (app->first_sample) {
        app->first_sample = 0;
        memcpy(app->wheel_raw, s->wheel_raw, sizeof(app->wheel_raw));
        app->wheel_errors = logger_port_wheel_errors();
    }
    uint8_t errors = logger_port_wheel_errors();
    if (errors != app->wheel_errors) {  // transitions the decoder could not count: the odometry has lost counts
        logger_event(app, s->t_us, LOGFMT_EVENT_ERROR, LOGFMT_CODE_WHEELS, (uint8_t)(errors - app->wheel_errors));
        app->wheel_errors = errors;
    }
    uint8_t imus = (uint8_t)(((app->in_plan >> LOGGER_PART_IMU_HEAD) & 1u) + ((app->in_plan >> LOGGER_PART_IMU_TAIL) & 1u));
    if (s->lost) {
        app->overruns += s->lost;
        logger_ring_drop(&app->ring, (uint32_t)s->lost + (uint32_t)s->lost_imu * imus);
    }
    LogfmtEnc enc;
    enc.t_us = s->t_us;
    int32_t* counts = app->wheel_counts;
    for (uint8_t w = 0; w < 3; w++) {
        counts[w] += (int16_t)(uint16_t)(s->wheel_raw[w] - app->wheel_raw[w]);  // < 2^15 edges between samples
        app->wheel_raw[w] = s->wheel_raw[w];
    }
    enc.wheel_fl_counts = counts[0];
    enc.wheel_fr_counts = counts[1];
    enc.wheel_r_counts = counts[2];
    enc.flags = s->run ? LOGFMT_ENC_RUN : 0;
    app->run = s->run;
    uint8_t x = 0;
    if (app->in_plan & (1u << LOGGER_PART_JOINT)) {
        uint8_t st = s->status[x++];
        if (st == SENSOR_OK) {
            const uint8_t* d = s->data;
            app->joint_raw = (uint16_t)((d[1] & 0x0F) << 8 | d[2]);
            bool magnet = (d[0] & AS5600_STATUS_MD) && !(d[0] & (AS5600_STATUS_ML | AS5600_STATUS_MH));
            if (!magnet) {
                enc.flags |= LOGFMT_ENC_JOINT_MAGNET;
            }
            logger_sampled_health(app, LOGGER_PART_JOINT, magnet ? LOGGER_OK : LOGGER_NOMAGNET, s->t_us, st);
        } else {
            enc.flags |= LOGFMT_ENC_JOINT_ERR;
            if (st != LOGGER_XFER_SKIPPED) {
                logger_sampled_health(app, LOGGER_PART_JOINT, logger_health_of(st), s->t_us, st);
            }
        }
    } else {
        enc.flags |= LOGFMT_ENC_JOINT_ERR;
    }
    enc.joint_raw = app->joint_raw;
    // A sample goes into the log whole, or not at all (an overrun): its records never straddle a drop.
    uint8_t records = (uint8_t)(1 + (s->imu ? imus : 0));
    uint16_t bytes = (uint16_t)(1 + sizeof(enc) + (records - 1) * (1 + sizeof(LogfmtImu)));
    if (app->slow_ticks) {
        bytes = (uint16_t)(bytes + 1 + sizeof(LogfmtEvent));  // the card_slow event goes first
    }
    if (!logger_ring_can_take(&app->ring, bytes)) {
        if (!app->ring.full) {  // past the file's end nothing is lost from the log
            if (app->slow_ticks++ == 0) {
                app->slow_from_us = s->t_us;
            }
            app->overruns++;
            logger_ring_drop(&app->ring, records);
        }
        return;
    }
    if (app->slow_ticks) {  // the ring has room again: how many ticks the slow card cost, from the first one lost
        logger_event(app, app->slow_from_us, LOGFMT_EVENT_ERROR, LOGFMT_CODE_CARD_SLOW, (int32_t)app->slow_ticks);
        app->slow_ticks = 0;
    }
    logger_ring_append(&app->ring, LOGFMT_STREAM_ENC, &enc, sizeof(enc));
    app->samples++;
    if (s->imu) {
        for (uint8_t k = 0; k < 2; k++) {
            if (!(app->in_plan & (1u << (LOGGER_PART_IMU_HEAD + k)))) {
                continue;
            }
            LogfmtImu rec;
            logger_imu_record(app, s, k, x, &rec);
            x = (uint8_t)(x + 3);
            logger_ring_append(&app->ring, (uint8_t)(LOGFMT_STREAM_IMU_HEAD + k), &rec, sizeof(rec));
        }
    }
}

// Every sample and RUN edge the board has, in time order, into the ring.
static void logger_take_all(LoggerApp* app)
{
    for (;;) {
        const LoggerSample* s = logger_port_sample_peek();
        LoggerEdge e;
        bool edge = logger_port_edge_peek(&e);
        if (!s && !edge) {
            return;
        }
        if (edge && (!s || (int32_t)(e.t_us - s->t_us) < 0)) {
            logger_port_edge_pop();
            app->run = e.level;
            logger_event(app, e.t_us, LOGFMT_EVENT_RUN_EDGE, LOGFMT_CODE_NONE, e.level);
        } else {
            logger_take_sample(app, s);
            logger_port_sample_pop();
        }
    }
}

// Forgets every sample and edge the board still holds.
static void logger_discard_all(void)
{
    LoggerEdge e;
    while (logger_port_sample_peek()) {
        logger_port_sample_pop();
    }
    while (logger_port_edge_peek(&e)) {
        logger_port_edge_pop();
    }
}

// ---- the log on the card ----------------------------------------------------------------------------------------

// A block the card has taken.
static void logger_block_written(LoggerApp* app, const uint8_t* block)
{
    app->blocks_written++;
    if (block[LOGFMT_OFF_KIND] == LOGFMT_KIND_DATA) {
        app->records_written += logfmt_data_count(block);
    }
}

// Writes what a card fault left undone to the log (app->repair): the trailer at repair_seq, then the real size (only
// once the trailer is there, or given up on with last_try: a smaller size frees the clusters past it).
static void logger_repair(LoggerApp* app, bool last_try)
{
    if (app->repair & LOGGER_REPAIR_TRAILER) {
        LogfmtWriter* w = &app->ring.writer;
        w->seq = app->repair_seq;
        w->crc32 = app->repair_crc32;
        w->records = app->records_written;
        uint8_t* io = logger_io_block(app);
        uint32_t crc = logfmt_trailer(w, io, app->ring.dropped, LOGFMT_END_CARD_ERROR);
        if (app->repair_seq < app->extent.block_count
            && sd_spi_write_block(&app->sd, app->extent.first_block + app->repair_seq, io) == SD_SPI_OK) {
            app->blocks_written = app->repair_seq + 1;
            app->crc32 = crc;
            app->crc32_valid = 1;
            app->repair &= (uint8_t)~LOGGER_REPAIR_TRAILER;
        } else if (last_try) {
            app->repair &= (uint8_t)~LOGGER_REPAIR_TRAILER;  // the blocks before it are the log
        }
    }
    if (app->repair == LOGGER_REPAIR_SIZE) {
        Pcf8523DateTime t;
        bool valid = logger_rtc_now(app, &t);
        if (fat32_finalize(&app->fs, &app->file, app->blocks_written * LOGFMT_BLOCK_SIZE, logger_datetime(&t, valid))
            == FAT32_OK) {
            app->repair = 0;
        }
    }
}

// Ends a log the card failed (the block `failed` was not taken, or NULL): sampling stops, the buffered blocks are
// lost, and when the card still answers a trailer goes where the failed block should have, so the file ends
// cleanly with every block before it; then the size. What cannot be done now is retried by `stop`. State FAULT.
static void logger_card_fault(LoggerApp* app, uint8_t sd_status, const uint8_t* failed)
{
    logger_port_sampling_stop();
    logger_discard_all();
    bool removed = sd_status == SD_SPI_ERR_TIMEOUT || sd_status == SD_SPI_ERR_BUSY_TIMEOUT;
    app->repair_seq = failed ? logfmt_get_u32(failed + LOGFMT_OFF_SEQ) : app->ring.writer.seq;
    app->repair_crc32 = failed ? logfmt_get_u32(failed + LOGFMT_OFF_CRC32_PREV) : app->ring.writer.crc32;
    logger_ring_discard(&app->ring);
    app->crc32_valid = 0;
    app->repair = removed ? LOGGER_REPAIR_SIZE : (uint8_t)(LOGGER_REPAIR_SIZE | LOGGER_REPAIR_TRAILER);
    if (removed) {
        app->card = LOGGER_ABSENT;
    } else {
        if (app->sd.session) {
            sd_spi_write_stop(&app->sd);
        }
        logger_repair(app, false);
        app->card = LOGGER_ERROR;  // mounted afresh before its next use
    }
    logger_enter(app, PROTO_STATE_FAULT, removed ? PROTO_FAULT_CARD_REMOVED : PROTO_FAULT_CARD_WRITE_ERROR);
}

// `stop` in FAULT: the repairs a card fault left undone, on the card mounted afresh, if it still holds the log.
static void logger_repair_later(LoggerApp* app)
{
    if (app->repair == 0 || logger_card(app, true) != PROTO_ERR_OK) {
        return;
    }
    Fat32File f;
    if (fat32_find(&app->fs, app->file.name, &f) != FAT32_OK || f.first_cluster != app->file.first_cluster
        || f.entry_block != app->file.entry_block || f.entry_offset != app->file.entry_offset) {
        app->repair = 0;  // another card, or the log is gone
        return;
    }
    app->file = f;
    logger_repair(app, true);
    logger_update_free(app);
}

// Closes the log: the part-filled block, every buffered block, the trailer, the session, the file's size. Sampling
// must be stopped. False after a card fault (handled: state FAULT).
static bool logger_close(LoggerApp* app, uint8_t end_reason)
{
    logger_ring_flush(&app->ring);
    uint8_t* b;
    while ((b = logger_ring_front(&app->ring)) != NULL) {
        uint8_t st = logger_write_wait(app, b);
        if (st != SD_SPI_OK) {
            logger_card_fault(app, st, b);
            return false;
        }
        logger_block_written(app, b);
        logger_ring_pop(&app->ring);
    }
    uint8_t* io = logger_io_block(app);
    uint32_t crc = logfmt_trailer(&app->ring.writer, io, app->ring.dropped, end_reason);
    uint8_t st = logger_write_wait(app, io);
    if (st != SD_SPI_OK) {
        logger_card_fault(app, st, io);
        return false;
    }
    logger_block_written(app, io);
    app->crc32 = crc;
    app->crc32_valid = 1;
    st = sd_spi_write_stop(&app->sd);
    if (st != SD_SPI_OK) {
        app->crc32_valid = 0;  // the card may not have kept the trailer
        app->repair = LOGGER_REPAIR_SIZE;
        logger_enter(app, PROTO_STATE_FAULT, st == SD_SPI_ERR_TIMEOUT ? PROTO_FAULT_CARD_REMOVED
                                                                       : PROTO_FAULT_CARD_WRITE_ERROR);
        app->card = st == SD_SPI_ERR_TIMEOUT ? LOGGER_ABSENT : LOGGER_ERROR;
        return false;
    }
    Pcf8523DateTime t;
    bool valid = logger_rtc_now(app, &t);
    if (fat32_finalize(&app->fs, &app->file, app->blocks_written * LOGFMT_BLOCK_SIZE, logger_datetime(&t, valid))
        != FAT32_OK) {
        app->card = LOGGER_ERROR;
    }
    logger_update_free(app);
    return true;
}

// The preallocated file is full: the log ends with its trailer and the fault FILE_FULL is latched.
static void logger_file_full(LoggerApp* app)
{
    logger_port_sampling_stop();
    logger_discard_all();  // past the file's end
    if (logger_close(app, LOGFMT_END_CARD_FULL)) {
        logger_enter(app, PROTO_STATE_FAULT, PROTO_FAULT_FILE_FULL);
    }
}

// Finished blocks to the card while it takes them (never waits for a busy card).
static void logger_write_ready(LoggerApp* app)
{
    uint8_t* b;
    app->card_waiting = 0;
    while ((b = logger_ring_front(&app->ring)) != NULL) {
        uint8_t st = sd_spi_write_next(&app->sd, b);
        if (st == SD_SPI_BUSY) {
            app->card_waiting = 1;
            return;
        }
        if (st != SD_SPI_OK) {
            logger_card_fault(app, st, b);
            return;
        }
        logger_block_written(app, b);
        logger_ring_pop(&app->ring);
    }
}

void logger_app_poll(LoggerApp* app, uint32_t now_us)
{
    logger_clock(app, now_us);
    if (app->state != PROTO_STATE_LOGGING) {
        return;
    }
    logger_take_all(app);
    logger_write_ready(app);
    if (app->state == PROTO_STATE_LOGGING && app->ring.full) {
        logger_file_full(app);
    }
}

bool logger_app_busy(const LoggerApp* app)
{
    return app->state == PROTO_STATE_LOGGING && logger_ring_front(&app->ring) != NULL && !app->card_waiting;
}

// ---- commands ---------------------------------------------------------------------------------------------------

// The trial's metadata for the header: "key=value" lines.
static void logger_meta(const LoggerApp* app, const char* trial_id, char* meta, size_t cap)
{
    static const char* const KEYS[4] = {"amp_deg=", "freq_hz=", "beta_rad=", "track_width_m="};
    const float values[4] = {app->params.amp_deg, app->params.freq_hz, app->params.beta_rad, app->params.track_width_m};
    size_t n = 0;
    meta[0] = '\0';
    static const char TRIAL[] = "trial_id=";
    if (n + sizeof(TRIAL) + strlen(trial_id) + 1 < cap) {
        memcpy(meta + n, TRIAL, sizeof(TRIAL) - 1);
        n += sizeof(TRIAL) - 1;
        memcpy(meta + n, trial_id, strlen(trial_id));
        n += strlen(trial_id);
    }
    for (uint8_t i = 0; i < 4; i++) {
        size_t k = strlen(KEYS[i]);
        if (n + 1 + k + 24 >= cap) {
            break;
        }
        meta[n++] = '\n';
        memcpy(meta + n, KEYS[i], k);
        n += k;
        n += proto_format_float(meta + n, cap - n, values[i], PROTO_FLOAT_DECIMALS);
    }
    meta[n] = '\0';
}

// Stops the reads and forgets the log being started (its file deleted) after a failure during `start`.
static void logger_start_failed(LoggerApp* app, int16_t seq, uint8_t err)
{
    if (app->sd.session) {
        sd_spi_write_stop(&app->sd);
    }
    fat32_delete(&app->fs, app->file_name);
    strcpy(app->file_name, "-");
    app->card = LOGGER_ERROR;  // mounted afresh before its next use
    logger_reply_error(seq, err, NULL);
}

// `start WORD`: a new preallocated log, its header, then sampling.
static void logger_cmd_start(LoggerApp* app, const ProtoRequest* req)
{
    uint8_t err = logger_card(app, true);
    uint16_t count = 0;
    uint32_t highest = 0;
    if (err == PROTO_ERR_OK) {
        err = logger_scan(app, 0xFFFF, NULL, &count, &highest);
    }
    if (err == PROTO_ERR_OK && highest >= LOGGER_LOG_NUMBER_MAX) {
        err = PROTO_ERR_CARD_FULL;
    }
    if (err != PROTO_ERR_OK) {
        logger_reply_error(req->seq, err, NULL);
        return;
    }
    char name[13];
    strcpy(name, "LOG00000.BIN");
    for (uint32_t n = highest + 1, i = 7; i >= 3; i--, n /= 10u) {
        name[i] = (char)('0' + n % 10u);
    }
    Pcf8523DateTime t;
    bool rtc_valid = logger_rtc_now(app, &t);
    uint32_t unix_s = 0;
    if (rtc_valid) {
        pcf8523_to_unix_s(&t, &unix_s);
    }
    logger_probe_sensors(app);
    uint8_t st = fat32_create_contiguous(&app->fs, name, (uint32_t)app->params.file_mb * LOGGER_BLOCKS_PER_MIB,
                                         logger_datetime(&t, rtc_valid), 0, &app->file, &app->extent);
    if (st != FAT32_OK) {
        logger_reply_error(req->seq, logger_fat_error(app, st), NULL);
        return;
    }
    strcpy(app->file_name, name);
    uint32_t log_id = unix_s ^ app->now_us ^ (highest + 1) << 16;
    logger_ring_reset(&app->ring, log_id, app->extent.block_count - 1);
    app->blocks_written = 0;
    app->records_written = 0;
    app->samples = 0;
    app->overruns = 0;
    app->slow_ticks = 0;
    app->crc32_valid = 0;
    app->repair = 0;
    memset(app->wheel_counts, 0, sizeof(app->wheel_counts));
    memset(app->imu_last, 0, sizeof(app->imu_last));
    app->first_sample = 1;
    if (sd_spi_write_start(&app->sd, app->extent.first_block, app->extent.block_count) != SD_SPI_OK) {
        logger_start_failed(app, req->seq, PROTO_ERR_CARD_ERROR);
        return;
    }

    char meta[96];
    logger_meta(app, req->word, meta, sizeof(meta));
    LogfmtHeaderInfo info;
    memset(&info, 0, sizeof(info));
    info.board = PROTO_BOARD;
    info.fw = LOGGER_APP_FW_VERSION;
    info.build = app->build_id;
    info.meta = meta;
    info.calib = logfmt_calib_defaults();
    info.calib.wheel_counts_per_rev = (uint32_t)app->params.wheel_counts_per_rev;
    info.calib.wheel_diameter_um = (uint32_t)(app->params.wheel_diameter_m * 1e6f + 0.5f);
    info.calib.wheel_decoder = logger_port_wheel_decoder();
    info.calib.joint_zero_raw = (uint16_t)app->params.joint_zero_raw;
    Lsm9ds1Scales scales;
    Lsm9ds1 configured = app->imu[0];
    configured.accel_range = LOGGER_ACCEL_RANGE;  // the ranges every IMU is configured to
    configured.gyro_range = LOGGER_GYRO_RANGE;
    configured.mag_range = LOGGER_MAG_RANGE;
    lsm9ds1_scales(&configured, &scales);
    info.calib.accel_range_g = (uint8_t)scales.accel_full_scale_g;
    info.calib.gyro_range_dps = scales.gyro_full_scale_dps;
    info.calib.mag_range_gauss = (uint8_t)scales.mag_full_scale_gauss;
    info.rtc = {t.year, t.month, t.day, t.hour, t.minute, t.second, (uint8_t)rtc_valid};
    info.t0_us = app->now_us;
    info.rate_hz = (uint16_t)app->params.sample_hz;
    info.imu_decimation = (uint8_t)app->params.imu_div;
    uint8_t* io = logger_io_block(app);
    uint8_t blocks = logfmt_header_block(io, 0, &info);  // about 22 ms a block on the AVR: before sampling starts
    for (uint8_t i = 0; i < blocks; i++) {
        if (i > 0) {
            logfmt_header_block(io, i, &info);
        }
        logger_ring_finish_other(&app->ring, io);
        if (logger_write_wait(app, io) != SD_SPI_OK) {
            logger_start_failed(app, req->seq, PROTO_ERR_CARD_ERROR);
            return;
        }
        logger_block_written(app, io);
    }
    if (blocks == 0) {
        logger_start_failed(app, req->seq, PROTO_ERR_CARD_ERROR);
        return;
    }

    LoggerPlan plan;
    logger_plan(app, &plan);
    logger_discard_all();
    logger_port_sampling_start(&plan);
    logger_enter(app, PROTO_STATE_LOGGING, PROTO_FAULT_NONE);
    ProtoOut out;
    ProtoMsgStart msg = {app->file_name, app->extent.block_count};
    logger_begin(&out, req->seq);
    proto_out_msg_start(&out, &msg);
    proto_out_end(&out);
}

// `stop`: close the log (LOGGING), clear the fault (FAULT), nothing (IDLE); the counts of the log it closed.
static void logger_cmd_stop(LoggerApp* app, const ProtoRequest* req)
{
    bool closed = app->state != PROTO_STATE_IDLE;
    if (app->state == PROTO_STATE_LOGGING) {
        logger_port_sampling_stop();
        logger_take_all(app);
        if (logger_close(app, LOGFMT_END_STOP)) {
            logger_enter(app, PROTO_STATE_IDLE, PROTO_FAULT_NONE);
        }
    } else if (app->state == PROTO_STATE_FAULT) {
        logger_repair_later(app);
        logger_enter(app, PROTO_STATE_IDLE, PROTO_FAULT_NONE);
    }
    char crc[9];
    logger_hex(crc, app->crc32, 8);
    ProtoMsgStop msg = {"-", 0, 0, 0, "-"};
    if (closed) {
        msg = {app->file_name, app->samples, app->blocks_written, app->overruns, app->crc32_valid ? crc : "-"};
    }
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_stop(&out, &msg);
    proto_out_end(&out);
}

// `ls [UINT]`: one log of the card's root folder, whether it ends with its trailer, and the trailer's checksum.
static void logger_cmd_ls(LoggerApp* app, const ProtoRequest* req)
{
    uint32_t index = req->uints[0];
    uint8_t err = logger_card(app, index == 0);
    Fat32File f;
    uint16_t count = 0;
    uint32_t highest;
    if (err == PROTO_ERR_OK) {
        err = logger_scan(app, index > 0xFFFE ? 0xFFFE : (uint16_t)index, &f, &count, &highest);
    }
    if (err == PROTO_ERR_OK && index >= count) {
        err = PROTO_ERR_NO_FILE;
    }
    uint8_t complete = 0;
    uint32_t crc32 = 0;
    if (err == PROTO_ERR_OK && f.size_bytes >= LOGFMT_BLOCK_SIZE && f.size_bytes % LOGFMT_BLOCK_SIZE == 0) {
        uint32_t block = 0;
        uint8_t* io = logger_io_block(app);
        err = logger_file_block(app, &f, f.size_bytes / LOGFMT_BLOCK_SIZE - 1, &block);
        if (err == PROTO_ERR_OK) {
            err = logger_read_block(app, block, io);
        }
        if (err == PROTO_ERR_OK && logfmt_block_valid(io) && io[LOGFMT_OFF_KIND] == LOGFMT_KIND_TRAILER) {
            complete = 1;
            crc32 = logfmt_get_u32(io + LOGFMT_OFF_CRC32_PREV);
        }
    }
    if (err != PROTO_ERR_OK) {
        logger_reply_error(req->seq, err, NULL);
        return;
    }
    char crc[9];
    logger_hex(crc, crc32, 8);
    ProtoMsgLs msg = {(uint16_t)index, count, f.name, f.size_bytes, complete, complete ? crc : "-"};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_ls(&out, &msg);
    proto_out_end(&out);
}

// `rm WORD`.
static void logger_cmd_rm(LoggerApp* app, const ProtoRequest* req)
{
    uint8_t err = logger_card(app, true);
    if (err == PROTO_ERR_OK) {
        err = logger_fat_error(app, fat32_delete(&app->fs, req->word));
    }
    if (err != PROTO_ERR_OK) {
        logger_reply_error(req->seq, err, NULL);
        return;
    }
    logger_update_free(app);
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_ok(&out, PROTO_CMD_RM);
    proto_out_end(&out);
}

// ---- downloads: `read` ------------------------------------------------------------------------------------------
//
// A chunk is streamed from the card (CMD18) into a FIFO that is all of mem, block by block as the link frees room
// for it; its CRC-16 goes in the text reply, then its bytes are queued to the link straight from the FIFO and the
// command returns, so the next request is read and its chunk filled while this one is sent. The board keeps the
// reply text behind the bytes queued before it. Every other command first waits for the link to send the FIFO.

static const uint8_t LOGGER_DL_CHUNK_BLOCKS = PROTO_CHUNK_MAX / LOGFMT_BLOCK_SIZE + 1;  // an unaligned chunk's blocks
static const uint32_t LOGGER_DL_MAP_CLUSTERS = 128;  // FAT entries one mapping step reads: one or two FAT blocks

// Bytes of mem free for the chunk being filled, of which `filled` bytes are in it already.
static uint16_t logger_dl_room(uint16_t filled)
{
    return (uint16_t)(LOGGER_APP_MEM_SIZE - logger_port_bulk_left() - filled);
}

// Waits until the link has sent every byte of the FIFO (mem is then free for other uses).
static void logger_dl_drain(void)
{
    while (logger_port_bulk_left() > 0) {
    }
}

// Before any command but `read`: the FIFO sent, and the download's file forgotten (the card may change).
static void logger_dl_end(LoggerApp* app)
{
    logger_dl_drain();
    app->dl.file.name[0] = '\0';
    app->dl.run.block_count = 0;
}

// Points the file system's buffer at 512 bytes of mem the FIFO does not use (waiting for the link to free them, at
// most 1024 bytes' time), for the directory and FAT reads of a `read`; logger_dl_scratch_end gives it back.
static void logger_dl_scratch(LoggerApp* app)
{
    uint16_t to_end = (uint16_t)(LOGGER_APP_MEM_SIZE - app->dl.head);
    bool at_head = to_end >= LOGFMT_BLOCK_SIZE;
    uint16_t need = at_head ? LOGFMT_BLOCK_SIZE : (uint16_t)(to_end + LOGFMT_BLOCK_SIZE);
    while (logger_dl_room(0) < need) {
    }
    app->fs.buf = app->mem + (at_head ? app->dl.head : 0);
}

static void logger_dl_scratch_end(LoggerApp* app)
{
    app->fs.buf = logger_io_block(app);
}

// The download's file: the one of the last `read` when the name is the same, else looked up (case-insensitive).
static uint8_t logger_dl_open(LoggerApp* app, const char* name)
{
    LoggerDownload* dl = &app->dl;
    if (dl->file.name[0] != '\0' && proto_text_equal(dl->file.name, name)) {
        return PROTO_ERR_OK;
    }
    dl->file.name[0] = '\0';
    dl->run.block_count = 0;
    Fat32File f;
    logger_dl_scratch(app);
    uint8_t err = logger_fat_error(app, fat32_find(&app->fs, name, &f));
    logger_dl_scratch_end(app);
    if (err == PROTO_ERR_OK) {
        dl->file = f;
    }
    return err;
}

// The card block of the download file's block `index`: from the mapped run, else after mapping more of the chain
// (a run that continues contiguously is merged, so a log, one contiguous run, is mapped once however far it is
// read; a block before the run maps afresh from the first cluster).
static uint8_t logger_dl_block(LoggerApp* app, uint32_t index, uint32_t* block)
{
    LoggerDownload* dl = &app->dl;
    uint8_t err = PROTO_ERR_OK;
    bool scratch = false;
    while (index < dl->run_index || index - dl->run_index >= dl->run.block_count) {
        if (!scratch) {
            logger_dl_scratch(app);
            scratch = true;
        }
        if (dl->run.block_count == 0 || index < dl->run_index) {
            dl->run_index = 0;
            dl->run.block_count = 0;
            dl->run.next_cluster = dl->file.first_cluster;
        }
        if (dl->run.next_cluster == 0) {
            err = PROTO_ERR_CARD_ERROR;  // the chain ends before the size says
            break;
        }
        Fat32Extent e;
        uint8_t st = fat32_extent(&app->fs, dl->run.next_cluster, LOGGER_DL_MAP_CLUSTERS, &e);
        if (st != FAT32_OK) {
            dl->run.block_count = 0;
            err = logger_fat_error(app, st);
            break;
        }
        if (dl->run.block_count > 0 && e.first_block == dl->run.first_block + dl->run.block_count) {
            dl->run.block_count += e.block_count;
            dl->run.next_cluster = e.next_cluster;
        } else {
            dl->run_index += dl->run.block_count;
            dl->run = e;
        }
    }
    if (scratch) {
        logger_dl_scratch_end(app);
    }
    *block = dl->run.first_block + (index - dl->run_index);
    return err;
}

// Streams `length` bytes of the chunk, from byte `skip` of blocks[0] on, into the FIFO at its head (each block once
// the link has freed room for it, the card paused meanwhile), with their CRC-16. The head moves on only on success.
static uint8_t logger_dl_fill(LoggerApp* app, const uint32_t* blocks, uint8_t count, uint16_t skip, uint16_t length,
                              uint16_t* crc)
{
    SdSpi* sd = &app->sd;
    uint16_t head = app->dl.head;
    uint16_t filled = 0;
    uint8_t st = SD_SPI_OK;
    for (uint8_t i = 0; i < count && st == SD_SPI_OK; i++) {
        bool jump = i > 0 && blocks[i] != blocks[i - 1] + 1;  // the next run of a fragmented file
        if (jump) {
            st = sd_spi_read_stop(sd);
        }
        if (st == SD_SPI_OK && (i == 0 || jump)) {
            st = sd_spi_read_start(sd, blocks[i]);
        }
        uint16_t n = (uint16_t)(LOGFMT_BLOCK_SIZE - skip);
        if (n > length - filled) {
            n = (uint16_t)(length - filled);
        }
        while (st == SD_SPI_OK && logger_dl_room(filled) < n) {
        }
        if (st == SD_SPI_OK) {
            st = sd_spi_read_next(sd);
        }
        if (st != SD_SPI_OK) {
            break;
        }
        sd_spi_read_bytes(sd, NULL, skip);
        skip = 0;
        uint16_t part = (uint16_t)(LOGGER_APP_MEM_SIZE - head);  // up to the end of mem, the rest from its start
        if (part > n) {
            part = n;
        }
        sd_spi_read_bytes(sd, app->mem + head, part, crc);  // the protocol's CRC-16 is the SD data CRC from 0xFFFF
        sd_spi_read_bytes(sd, app->mem, (uint16_t)(n - part), crc);
        head = (uint16_t)(n - part > 0 ? n - part : head + n);
        if (head == LOGGER_APP_MEM_SIZE) {
            head = 0;
        }
        filled = (uint16_t)(filled + n);
    }
    if (sd->reading) {
        uint8_t stopped = sd_spi_read_stop(sd);
        st = st == SD_SPI_OK ? stopped : st;
    }
    if (st != SD_SPI_OK) {
        app->card = st == SD_SPI_ERR_TIMEOUT ? LOGGER_ABSENT : LOGGER_ERROR;  // mounted afresh before its next use
        return PROTO_ERR_CARD_ERROR;
    }
    app->dl.head = head;
    return PROTO_ERR_OK;
}

// `read WORD OFFSET LENGTH`: the reply with the chunk's CRC-16, then its bytes from the FIFO (sent meanwhile).
static void logger_cmd_read(LoggerApp* app, const ProtoRequest* req)
{
    uint32_t offset = req->uints[0];
    uint32_t length = req->uints[1];
    uint8_t err = PROTO_ERR_OK;
    if (length == 0 || length > PROTO_CHUNK_MAX) {
        err = PROTO_ERR_OUT_OF_RANGE;
    } else if (app->card != LOGGER_OK) {
        logger_dl_drain();  // the mount uses the I/O block
        err = logger_card(app, false);
    }
    if (err == PROTO_ERR_OK) {
        err = logger_dl_open(app, req->word);
    }
    const Fat32File* f = &app->dl.file;
    if (err == PROTO_ERR_OK && offset >= f->size_bytes) {
        err = PROTO_ERR_OUT_OF_RANGE;
    }
    uint32_t blocks[LOGGER_DL_CHUNK_BLOCKS];
    uint16_t skip = (uint16_t)(offset % LOGFMT_BLOCK_SIZE);
    uint16_t crc = PROTO_CRC16_INIT;
    if (err == PROTO_ERR_OK) {
        if (length > f->size_bytes - offset) {
            length = f->size_bytes - offset;
        }
        uint8_t count = (uint8_t)((skip + length + LOGFMT_BLOCK_SIZE - 1) / LOGFMT_BLOCK_SIZE);
        for (uint8_t i = 0; i < count && err == PROTO_ERR_OK; i++) {
            err = logger_dl_block(app, offset / LOGFMT_BLOCK_SIZE + i, &blocks[i]);
        }
        if (err == PROTO_ERR_OK) {
            err = logger_dl_fill(app, blocks, count, skip, (uint16_t)length, &crc);
        }
    }
    if (err != PROTO_ERR_OK) {
        logger_reply_error(req->seq, err, NULL);
        return;
    }
    char crc_hex[5];
    logger_hex(crc_hex, crc, 4);
    ProtoMsgRead msg = {f->name, offset, length, crc_hex};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_read(&out, &msg);
    proto_out_end(&out);
    uint16_t end = app->dl.head;
    uint16_t start = (uint16_t)(end >= length ? end - length : end + LOGGER_APP_MEM_SIZE - length);
    if (start < end) {
        logger_port_bulk_write(app->mem + start, length);
    } else {
        logger_port_bulk_write(app->mem + start, LOGGER_APP_MEM_SIZE - start);
        if (end > 0) {
            logger_port_bulk_write(app->mem, end);
        }
    }
}

// `rtc [UINT]`: read, or set then read back.
static void logger_cmd_rtc(LoggerApp* app, const ProtoRequest* req)
{
    Pcf8523DateTime t;
    if (req->argc > 1) {
        if (req->uints[0] < PCF8523_UNIX_MIN_S || req->uints[0] > PCF8523_UNIX_MAX_S) {
            logger_reply_error(req->seq, PROTO_ERR_OUT_OF_RANGE, "2000..2099");
            return;
        }
        pcf8523_from_unix_s(req->uints[0], &t);
        uint8_t st = pcf8523_set_time(&app->rtc, &t);
        if (st == SENSOR_ERR_STATE) {
            pcf8523_init(&app->rtc, app->buses->i2c);
            st = pcf8523_set_time(&app->rtc, &t);
        }
        if (st != SENSOR_OK) {
            app->health[LOGGER_PART_RTC] = logger_health_of(st);
            logger_reply_error(req->seq, PROTO_ERR_SENSOR_ERROR, "rtc");
            return;
        }
    }
    bool valid = logger_rtc_now(app, &t);
    uint32_t unix_s = 0;
    if (!valid && app->health[LOGGER_PART_RTC] != LOGGER_UNSET) {
        logger_reply_error(req->seq, PROTO_ERR_SENSOR_ERROR, "rtc");
        return;
    }
    if (pcf8523_to_unix_s(&t, &unix_s) != SENSOR_OK) {
        unix_s = 0;
    }
    ProtoMsgRtc msg = {unix_s, (uint8_t)valid};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_rtc(&out, &msg);
    proto_out_end(&out);
}

// `zero`: the AS5600's RAW ANGLE now becomes joint_zero_raw (in RAM; `save` keeps it).
static void logger_cmd_zero(LoggerApp* app, const ProtoRequest* req)
{
    uint16_t raw = 0;
    uint8_t st = as5600_init(&app->joint, app->buses->i2c);
    if (st == SENSOR_OK) {
        st = as5600_read_raw_angle(&app->joint, &raw);
    }
    app->health[LOGGER_PART_JOINT] = logger_health_of(st);
    if (st != SENSOR_OK) {
        logger_reply_error(req->seq, PROTO_ERR_SENSOR_ERROR, logger_app_health_name(logger_health_of(st)));
        return;
    }
    param_table_set(&app->params, PROTO_PARAM_JOINT_ZERO_RAW, raw);
    ProtoMsgZero msg = {raw};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_zero(&out, &msg);
    proto_out_end(&out);
}

// `status`: from what the app knows; nothing is probed (it is answered while logging too).
static void logger_cmd_status(LoggerApp* app, const ProtoRequest* req)
{
    const uint8_t* h = app->health;
    uint8_t run = app->state == PROTO_STATE_LOGGING ? app->run : logger_port_run();
    ProtoMsgStatus msg = {app->state, app->fault, app->ms, app->file_name, app->samples, app->blocks_written,
                          app->overruns, logger_app_health_name(app->card),
                          app->card == LOGGER_OK ? app->free_mb : 0, logger_app_health_name(h[LOGGER_PART_JOINT]),
                          logger_app_health_name(h[LOGGER_PART_IMU_HEAD]),
                          logger_app_health_name(h[LOGGER_PART_IMU_TAIL]), logger_app_health_name(h[LOGGER_PART_RTC]),
                          run, logger_port_wheel_decoder() == LOGGER_WHEELS_LS7366R_X4 ? "ls7366r_x4" : "pcint_x4"};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_status(&out, &msg);
    proto_out_end(&out);
}

// `selftest`: the card mounted afresh, every sensor identified (and the IMUs configured) again.
static void logger_cmd_selftest(LoggerApp* app, const ProtoRequest* req)
{
    logger_card(app, true);
    logger_probe_sensors(app);
    const uint8_t* h = app->health;
    ProtoMsgSelftest msg = {logger_app_health_name(app->card), logger_app_health_name(h[LOGGER_PART_JOINT]),
                            logger_app_health_name(h[LOGGER_PART_IMU_HEAD]),
                            logger_app_health_name(h[LOGGER_PART_IMU_TAIL]), logger_app_health_name(h[LOGGER_PART_RTC])};
    ProtoOut out;
    logger_begin(&out, req->seq);
    proto_out_msg_selftest(&out, &msg);
    proto_out_end(&out);
}

// help, id, get, set, save: the drive's replies.
static void logger_cmd_simple(LoggerApp* app, const ProtoRequest* req)
{
    uint8_t cmd = req->cmd;
    if (cmd == PROTO_CMD_SET) {
        if (param_table_set(&app->params, req->param, req->value) != PARAM_TABLE_SET_OK) {
            logger_reply_error(req->seq, PROTO_ERR_OUT_OF_RANGE, NULL);
            return;
        }
        if (req->param == PROTO_PARAM_I2C_KHZ) {
            logger_port_i2c_khz((uint16_t)app->params.i2c_khz);
        }
    } else if (cmd == PROTO_CMD_SAVE) {
        uint8_t image[PARAM_TABLE_IMAGE_SIZE];
        size_t n = param_table_encode(&app->params, image, sizeof(image));
        if (n == 0 || !logger_port_save(image, n)) {
            logger_reply_error(req->seq, PROTO_ERR_SAVE_FAILED, NULL);
            return;
        }
    }
    ProtoOut out;
    logger_begin(&out, req->seq);
    if (cmd == PROTO_CMD_HELP) {
        proto_out_help(&out);
    } else if (cmd == PROTO_CMD_ID) {
        ProtoMsgId msg = {LOGGER_APP_FW_VERSION, app->build_id};
        proto_out_msg_id(&out, &msg);
    } else {
        proto_out_ok(&out, cmd);
        if (cmd == PROTO_CMD_GET || cmd == PROTO_CMD_SET) {
            for (uint8_t i = 0; i < PROTO_PARAM_COUNT; i++) {
                if (req->param == PROTO_PARAM_NONE || req->param == i) {
                    proto_out_param(&out, i, param_table_get(&app->params, i));
                }
            }
        }
    }
    proto_out_end(&out);
}

// Runs one parsed, allowed request; each command writes its own reply.
static void logger_execute(LoggerApp* app, const ProtoRequest* req)
{
    if (req->cmd != PROTO_CMD_READ) {
        logger_dl_end(app);
    }
    switch (req->cmd) {
    case PROTO_CMD_STATUS: logger_cmd_status(app, req); break;
    case PROTO_CMD_START: logger_cmd_start(app, req); break;
    case PROTO_CMD_STOP: logger_cmd_stop(app, req); break;
    case PROTO_CMD_LS: logger_cmd_ls(app, req); break;
    case PROTO_CMD_RM: logger_cmd_rm(app, req); break;
    case PROTO_CMD_READ: logger_cmd_read(app, req); break;
    case PROTO_CMD_RTC: logger_cmd_rtc(app, req); break;
    case PROTO_CMD_ZERO: logger_cmd_zero(app, req); break;
    case PROTO_CMD_SELFTEST: logger_cmd_selftest(app, req); break;
    default: logger_cmd_simple(app, req); break;
    }
}

void logger_app_byte(LoggerApp* app, uint8_t byte, uint32_t now_us)
{
    logger_clock(app, now_us);
    uint8_t event = proto_line_push(&app->line, byte);
    if (event == PROTO_LINE_NONE) {
        return;
    }
    ProtoRequest req;
    uint8_t err = proto_request_parse(&req, app->line.buf, app->line.len, event == PROTO_LINE_TOO_LONG);
    if (err == PROTO_ERR_OK && proto_request_allowed(&req, app->state)) {
        logger_execute(app, &req);
        return;
    }
    ProtoOut out;
    logger_begin(&out, req.seq);
    if (err != PROTO_ERR_OK) {
        proto_out_request_error(&out, &req, err);
    } else {
        proto_out_state_error(&out, &req, app->state);
    }
    proto_out_end(&out);
}

// ---- start-up ---------------------------------------------------------------------------------------------------

void logger_app_init(LoggerApp* app, const LoggerBuses* buses, const uint8_t* image, size_t len, uint32_t now_us,
                     const char* build_id)
{
    memset(app, 0, sizeof(*app));
    app->buses = buses;
    app->params_status = param_table_decode(&app->params, image, len);
    app->build_id = build_id;
    app->now_us = app->ms_us = now_us;
    app->state = PROTO_STATE_IDLE;
    app->fault = PROTO_FAULT_NONE;
    app->card = LOGGER_ABSENT;
    for (uint8_t i = 0; i < LOGGER_PARTS; i++) {
        app->health[i] = LOGGER_ABSENT;
    }
    strcpy(app->file_name, "-");
    logger_ring_init(&app->ring, app->mem, LOGGER_APP_RING_BLOCKS);
    proto_line_init(&app->line, app->line_buf, PROTO_LINE_MAX);

    ProtoOut out;
    ProtoMsgBoot boot = {LOGGER_APP_FW_VERSION};
    logger_begin(&out, PROTO_SEQ_ASYNC);
    proto_out_msg_boot(&out, &boot);
    proto_out_end(&out);
    if (app->params_status != PARAM_TABLE_OK) {
        ProtoMsgWarn warn = {"defaults", param_table_status_name(app->params_status)};
        logger_begin(&out, PROTO_SEQ_ASYNC);
        proto_out_msg_warn(&out, &warn);
        proto_out_end(&out);
    }
}

void logger_app_probe(LoggerApp* app, uint32_t now_us)
{
    logger_clock(app, now_us);
    logger_port_i2c_khz((uint16_t)app->params.i2c_khz);
    logger_probe_sensors(app);
    logger_card(app, true);
}
