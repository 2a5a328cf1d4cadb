// The logger's application: states, commands, samples into log blocks, the card writer and its faults; I/O passed in.
#ifndef LOGGER_APP_H
#define LOGGER_APP_H

#include <stddef.h>
#include <stdint.h>

#include "as5600.h"
#include "fat32.h"
#include "logfmt_block.h"
#include "logfmt_schema.h"
#include "logger_ring.h"
#include "lsm9ds1.h"
#include "param_table.h"
#include "pcf8523.h"
#include "proto_defs.h"
#include "proto_line.h"
#include "sd_spi.h"
#include "sensor_bus.h"

#define LOGGER_APP_FW_VERSION "0.1.0"

// RAM: LOGGER_APP_RING_BLOCKS log blocks (a card stall of 8 / 28.6 blocks/s = 0.28 s at 200 Hz with the IMUs on
// every tick is ridden out: 270 ms measured, benchmarks/bench_card_stall.py) plus one block for the file system, the header and the trailer. Outside a log, downloads
// (`read`) use all of it as the FIFO their chunks wait in while the link sends them: one chunk of PROTO_CHUNK_MAX
// bytes and the last block of the chunk before fit together, so the card is read while the link is busy.
#ifndef LOGGER_APP_RING_BLOCKS
#define LOGGER_APP_RING_BLOCKS 8
#endif
#define LOGGER_APP_MEM_SIZE ((LOGGER_APP_RING_BLOCKS + 1) * LOGFMT_BLOCK_SIZE)
static_assert(LOGGER_APP_MEM_SIZE >= PROTO_CHUNK_MAX + LOGFMT_BLOCK_SIZE, "a read chunk and a block must fit in mem");
static_assert(LOGGER_APP_MEM_SIZE <= 0xFFFF, "FIFO positions are 16-bit");

// One I2C register read the board's sampler makes on a tick: n bytes from reg of addr into LoggerSample.data.
struct LoggerXfer {
    uint8_t addr;
    uint8_t reg;     // as sent, flag bits included (the LSM9DS1 magnetometer's auto-increment bit)
    uint8_t n;
    uint8_t offset;  // where the bytes go in LoggerSample.data
};

static const uint8_t LOGGER_XFER_MAX = 7;          // the joint, then three reads per IMU
static const uint8_t LOGGER_SAMPLE_DATA_MAX = 43;  // 3 + 2 x 20 bytes
static const uint8_t LOGGER_XFER_SKIPPED = 0xFF;   // status of a transfer the bus was still too busy to start

// What the board samples: the clock, and the reads of each tick (the first n_every on every tick, the rest on
// every imu_div-th tick, the first tick included). Handed to logger_port_sampling_start.
struct LoggerPlan {
    uint16_t sample_hz;
    uint8_t imu_div;
    uint8_t n_every;
    uint8_t n_total;
    LoggerXfer xfer[LOGGER_XFER_MAX];
};

// One tick as the board took it: the encoders latched at t_us, then the plan's reads, each with its start time.
struct LoggerSample {
    uint32_t t_us;          // when the wheel counts were latched (the sample timer's interrupt)
    uint16_t wheel_raw[3];  // front-left, front-right, rear 4x counts, modulo 2^16 (the app extends them)
    uint8_t run;            // RUN line at t_us
    uint8_t imu;            // 1 when this tick's plan included the IMU reads
    uint8_t lost;           // ticks lost just before this one because the board's queue was full (saturates)
    uint8_t lost_imu;       // ... how many of them were IMU ticks
    uint8_t status[LOGGER_XFER_MAX];   // SensorStatus of each read made (SENSOR_OK, _NACK, _BUS) or SKIPPED
    uint16_t dt_us[LOGGER_XFER_MAX];   // when each read began, microseconds after t_us
    uint8_t data[LOGGER_SAMPLE_DATA_MAX];
};

// A RUN line change, timestamped by the pin interrupt.
struct LoggerEdge {
    uint32_t t_us;
    uint8_t level;
};

// The buses the board gives the application: the SD card's SPI and the sensors' I2C (blocking transfers, which the
// board serialises with its own sampling reads).
struct LoggerBuses {
    const SdSpiBus* sd;
    const SensorBus* i2c;
};

// What the board must provide (defined in the board folder, or by a host test harness).
// Writes bytes to the serial link (copied: the caller may reuse data at once), after everything written before.
void logger_port_write(const char* data, size_t len);
// Queues bytes for the serial link, after everything written before, to be sent straight from data: they must stay
// unchanged until logger_port_bulk_left no longer counts them. Returns at once while the board's queue has room
// (at least four runs).
void logger_port_bulk_write(const uint8_t* data, size_t len);
// Bytes of logger_port_bulk_write runs not sent yet (they are always the last ones queued).
size_t logger_port_bulk_left(void);
// Writes the parameter image to non-volatile memory; true when it reads back equal.
bool logger_port_save(const uint8_t* image, size_t len);
// Sets the I2C bus clock.
void logger_port_i2c_khz(uint16_t khz);
// Starts the sample clock with this plan (copied); the first tick comes one period later.
void logger_port_sampling_start(const LoggerPlan* plan);
// Stops the sample clock; returns once no read is in flight (samples already queued stay queued).
void logger_port_sampling_stop(void);
// The oldest finished sample, or NULL; it stays valid until logger_port_sample_pop.
const LoggerSample* logger_port_sample_peek(void);
void logger_port_sample_pop(void);
// The oldest RUN edge not yet taken (false when none, or while an older sample is still being read).
bool logger_port_edge_peek(LoggerEdge* edge);
void logger_port_edge_pop(void);
// The RUN line now.
uint8_t logger_port_run(void);
// How the board counts the wheels (the status reply's `wheels`, the log header's wheel_decoder): 4x quadrature either
// way, by the port K pin-change interrupt (the paper's wiring; about 54,000 edges/s per wheel) or by three LS7366R
// counters latched at each tick (no interrupt load at any wheel speed).
enum LoggerWheels : uint8_t { LOGGER_WHEELS_PCINT_X4 = 0, LOGGER_WHEELS_LS7366R_X4 = 1 };
uint8_t logger_port_wheel_decoder(void);
// Quadrature transitions the decoder could not count (both channels of a wheel changed at once), modulo 256.
uint8_t logger_port_wheel_errors(void);

// Health of a part, as status and selftest name it.
enum LoggerHealth : uint8_t {
    LOGGER_OK = 0,
    LOGGER_ABSENT,
    LOGGER_ERROR,
    LOGGER_NOMAGNET,  // the AS5600 answers but sees no usable magnet
    LOGGER_UNSET,     // the RTC answers but lost its time
};

// What a card fault left undone to its log (LoggerApp.repair): `stop` in FAULT retries it.
static const uint8_t LOGGER_REPAIR_SIZE = 1;     // the directory entry still says the preallocated size
static const uint8_t LOGGER_REPAIR_TRAILER = 2;  // the trailer (only after a write error: a removed card may have
                                                 // lost the last block it took, so no trailer vouches for it)

enum LoggerPart : uint8_t { LOGGER_PART_JOINT = 0, LOGGER_PART_IMU_HEAD, LOGGER_PART_IMU_TAIL, LOGGER_PART_RTC, LOGGER_PARTS };

// A download: the file consecutive `read`s fetch, with its blocks mapped run by run (kept from one `read` to the
// next, dropped by any other command and by a fresh mount), and the FIFO position in LoggerApp.mem.
struct LoggerDownload {
    Fat32File file;        // name[0] == 0: none open
    Fat32Extent run;       // the file's blocks [run_index, run_index + run.block_count); block_count 0: none mapped
    uint32_t run_index;
    uint16_t head;         // where the next chunk byte goes in mem; the link's bytes are the ones just before it
};

struct LoggerApp {
    ProtoParamValues params;
    LoggerRing ring;
    const LoggerBuses* buses;
    SdSpi sd;
    Fat32Device dev;         // the card as fat32's block device
    Fat32 fs;
    Fat32File file;          // the open (or last) log
    Fat32Extent extent;      // its blocks
    LoggerDownload dl;
    As5600 joint;
    Lsm9ds1 imu[2];
    Pcf8523 rtc;
    ProtoLine line;
    char line_buf[PROTO_LINE_MAX + 1];
    char file_name[13];      // "-" when none
    int32_t wheel_counts[3];   // since the log's first sample
    uint16_t wheel_raw[3];     // the board's 16-bit counts of the last sample
    uint8_t wheel_errors;      // the board's uncounted transitions (mod 256) at the last sample
    uint16_t joint_raw;        // last good AS5600 reading
    LogfmtImu imu_last[2];     // last good IMU values (repeated, flagged, when a read fails)
    uint32_t samples;          // enc records in the log
    uint32_t overruns;         // samples with records lost
    uint32_t slow_ticks;       // ticks lost since the ring last took one (the card was busy): its card_slow event ...
    uint32_t slow_from_us;     // ... and the first lost tick's t_us
    uint32_t blocks_written;   // blocks of the log on the card, header and trailer included
    uint32_t records_written;  // records in the data blocks on the card
    uint32_t crc32;            // the closed log's file checksum (valid when crc32_valid)
    uint32_t repair_seq;       // after a card fault: where the trailer goes (the first block not on the card) ...
    uint32_t repair_crc32;     // ... and the chain up to it
    uint32_t free_mb;          // the card's free space at the last look
    uint32_t now_us;
    uint32_t ms;               // milliseconds since boot (t_ms), kept past the 71.6 min wrap of now_us
    uint32_t ms_us;            // now_us at the last whole millisecond counted
    const char* build_id;
    uint8_t state;             // ProtoState
    uint8_t fault;             // ProtoFault
    uint8_t params_status;     // ParamTableStatus of the image read at boot
    uint8_t card;              // LoggerHealth of the card: OK once mounted
    uint8_t health[LOGGER_PARTS];
    uint8_t in_plan;           // bit k: part k is read by the sampler in this log
    uint8_t first_sample;      // 1 until the log's first sample (the wheel counts start there)
    uint8_t card_waiting;      // 1 after the card answered busy: the next poll (after any interrupt) tries again
    uint8_t crc32_valid;
    uint8_t repair;            // LOGGER_REPAIR_* still to do to the faulted log once the card answers again
    uint8_t run;
    uint8_t mem[LOGGER_APP_MEM_SIZE];  // the ring, then the I/O block; outside a log, the download FIFO
};

// Loads the parameters from the boot image (defaults and a warning when blank or corrupt) and sends the boot
// message; nothing touches a bus yet. build_id: a short string naming the build (e.g. a git commit).
void logger_app_init(LoggerApp* app, const LoggerBuses* buses, const uint8_t* image, size_t len, uint32_t now_us,
                     const char* build_id);

// Probes the sensors (identity, IMU configuration) and mounts the card; call once after init.
void logger_app_probe(LoggerApp* app, uint32_t now_us);

// Main-loop work: samples and RUN edges into blocks, finished blocks to the card, card faults. Never waits for the
// card while logging.
void logger_app_poll(LoggerApp* app, uint32_t now_us);

// True while finished blocks wait for a card that is ready for them (the main loop should not sleep). While the card
// is busy programming, the loop sleeps until the next interrupt (a sample tick, an encoder edge, a byte) and looks
// again: polling its busy flag without a pause would keep the core awake for nothing.
bool logger_app_busy(const LoggerApp* app);

// One received byte; complete lines are executed and answered through logger_port_write.
void logger_app_byte(LoggerApp* app, uint8_t byte, uint32_t now_us);

// Name of a health code ("ok", "absent", "error", "nomagnet", "unset").
const char* logger_app_health_name(uint8_t health);

#endif
