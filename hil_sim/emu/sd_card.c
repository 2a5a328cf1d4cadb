// sd_card: an SD card (SDHC or SDSC) in SPI mode backed by a disk image file; the bus contract is in sd_card.h.
#define _POSIX_C_SOURCE 200809L

#include "sd_card.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define SD_BLOCK_BYTES 512u
#define SD_FRAME_BYTES 6u                    // a command: 0x40|index, 4 argument bytes, CRC7<<1|1
#define SD_WRITE_BYTES (SD_BLOCK_BYTES + 2u) // a written block: data and its CRC16 (after the start token)
#define SD_SDHC_MIN_BLOCKS 1024u             // CSD 2.0 counts capacity in 512 KiB units
#define SD_SDSC_MAX_BLOCKS (4096u * 512u)    // CSD 1.0: 4096 x 512 (C_SIZE_MULT 7) x 512-byte blocks = 1 GiB
#define SD_NCR_MAX_BYTES 8u
#define SD_NEVER UINT64_MAX

// R1 bits (the first byte of every response).
#define SD_R1_IDLE 0x01
#define SD_R1_ILLEGAL 0x04
#define SD_R1_CRC_ERROR 0x08
#define SD_R1_ERASE_SEQ 0x10
#define SD_R1_ADDRESS 0x20   // misaligned address
#define SD_R1_PARAMETER 0x40 // argument out of range for this card (address beyond capacity, bad block length)

// Second byte of R2 (CMD13), sticky until read.
#define SD_R2_OUT_OF_RANGE 0x80
#define SD_R2_ERASE_PARAM 0x40
#define SD_R2_ERROR 0x04

// Tokens.
#define SD_TOKEN_START 0xFE       // single-block read/write, multi-block read, register read
#define SD_TOKEN_MULTI_WRITE 0xFC // each block of CMD25
#define SD_TOKEN_STOP 0xFD        // ends CMD25
#define SD_DATA_ACCEPTED 0x05
#define SD_DATA_CRC_ERROR 0x0B
#define SD_DATA_WRITE_ERROR 0x0D
#define SD_ERROR_TOKEN_ERROR 0x01        // read data error token: general error
#define SD_ERROR_TOKEN_OUT_OF_RANGE 0x08 // read data error token: out of range

#define SD_OCR_READY 0x80000000u // power-up done (not busy)
#define SD_OCR_CCS 0x40000000u   // card capacity status: block addressed
#define SD_OCR_VOLTAGES 0x00FF8000u
#define SD_HCS 0x40000000u // ACMD41/CMD1 argument: host supports high capacity

// What the bus side of the card is doing; a switch on this is the whole per-byte path.
enum {
    SD_PH_IDLE,       // no transfer: MISO 0xFF, MOSI scanned for a command
    SD_PH_RESP,       // sending a response (after the NCR delay), then going to resp_next
    SD_PH_READ,       // streaming data blocks (CMD17/18) or a register; MOSI scanned for CMD12
    SD_PH_WRITE_WAIT, // CMD24/25 accepted: waiting for a start or stop token
    SD_PH_WRITE_DATA, // receiving a block and its CRC
    SD_PH_BUSY,       // MISO 0x00 until busy_until (and busy_bytes more bytes); MOSI ignored
};

// Work the card finishes at busy_until; a power cut before then loses it.
enum { SD_PG_NONE, SD_PG_BLOCK, SD_PG_ERASE };

struct SdCard {
    int fd;
    int kind;
    uint32_t blocks;
    uint64_t capacity_bytes;

    // configuration
    uint8_t ncr_bytes;
    uint16_t access_bytes;
    uint64_t access_cycles;
    uint64_t busy_cycles;
    uint64_t stop_busy_cycles;
    uint32_t init_polls;
    uint32_t power_up_bytes;
    int fault;
    uint32_t limit_block;

    // stalls: some data blocks' busy lasts stall_cycles (sd_card_set_stall, sd_card_stall_next)
    uint64_t stall_cycles;
    uint32_t stall_every;   // every stall_every-th data block taken stalls (0: none)
    uint32_t stall_chance;  // ... and each with probability stall_chance / 2^32, from a seeded generator
    uint64_t stall_rng;
    uint64_t stall_next;    // the next data block stalls this long (0: not asked)
    uint64_t data_blocks;   // data blocks taken (the data response "accepted")
    uint64_t stalls, last_stall_cycle;

    // power, mode and SD state machine
    uint8_t powered;
    uint8_t selected;
    uint8_t spi_mode; // CMD0 seen since power-on
    uint8_t ready;    // initialisation finished (R1 idle bit clear)
    uint8_t app_cmd;  // the previous command was CMD55
    uint8_t cmd8_ok;  // CMD8 with a supported voltage since CMD0
    uint8_t crc_on;   // CMD59
    uint8_t status2;  // R2 error bits
    uint8_t erase_set;
    uint32_t deselected_bytes;
    uint32_t polls;
    uint32_t block_len;
    uint32_t erase_start, erase_end;
    uint64_t now;

    // command receiver
    uint8_t frame[SD_FRAME_BYTES];
    uint8_t frame_len;
    uint8_t stop_pending; // a command arrived during a read stream: it runs after one more (stuff) byte

    // bus phase and response
    uint8_t phase;
    uint8_t resp_next;
    uint8_t resp[8];
    uint8_t resp_len, resp_pos, resp_delay;

    // read stream
    uint8_t rd_multi, rd_counts, rd_error;
    uint16_t rd_len, rd_pos, rd_delay;
    uint32_t rd_unit;
    uint64_t rd_offset;
    uint64_t rd_ready_at;
    uint8_t rd_buf[1 + SD_BLOCK_BYTES + 2];

    // write
    uint8_t wr_multi;
    uint16_t wr_pos;
    uint32_t wr_good; // blocks programmed by the last CMD24/25 (ACMD22)
    uint64_t wr_block;
    uint8_t wr_buf[SD_WRITE_BYTES];

    // busy and programming
    uint8_t pending;
    uint8_t after_busy;
    uint8_t busy_bytes;
    uint64_t busy_len;
    uint64_t busy_until;
    uint64_t pg_block, pg_end;

    int io_error;
    uint8_t csd[16], cid[16], scr[8], sd_status[64];
    uint16_t crc16_table[256];
    uint64_t blocks_written, blocks_read, commands;
};

static const uint8_t sd_zeros[64 * SD_BLOCK_BYTES];

// ---- CRCs and registers ---------------------------------------------------------------------------------------------

// CRC7 (x^7 + x^3 + 1) of a command or register, as its 7-bit value.
static uint8_t sd_crc7(const uint8_t *p, size_t n) {
    uint8_t crc = 0;
    for (size_t i = 0; i < n; i++) {
        for (int bit = 7; bit >= 0; bit--) {
            uint8_t in = (uint8_t)((p[i] >> bit) & 1u);
            uint8_t top = (uint8_t)((crc >> 6) & 1u);
            crc = (uint8_t)((crc << 1) & 0x7Fu);
            if (in ^ top) crc ^= 0x09u;
        }
    }
    return crc;
}

static void sd_crc16_init(uint16_t *table) {
    for (unsigned i = 0; i < 256; i++) {
        uint16_t crc = (uint16_t)(i << 8);
        for (int k = 0; k < 8; k++) {
            unsigned shifted = (unsigned)crc << 1;
            crc = (uint16_t)((crc & 0x8000u) ? shifted ^ 0x1021u : shifted);
        }
        table[i] = crc;
    }
}

// CRC16-CCITT (poly 0x1021, initial 0) of a data block.
static uint16_t sd_crc16(const SdCard *c, const uint8_t *p, size_t n) {
    uint16_t crc = 0;
    for (size_t i = 0; i < n; i++) crc = (uint16_t)((crc << 8) ^ c->crc16_table[((crc >> 8) ^ p[i]) & 0xFFu]);
    return crc;
}

// Set bits [msb, msb - width + 1] of a big-endian register of reg_bytes bytes (bit 0 is the last byte's LSB).
static void sd_put_bits(uint8_t *reg, size_t reg_bytes, unsigned msb, unsigned width, uint32_t value) {
    for (unsigned k = 0; k < width; k++) {
        unsigned bit = msb - width + 1 + k;
        size_t byte = reg_bytes - 1 - bit / 8;
        uint8_t mask = (uint8_t)(1u << (bit % 8));
        if ((value >> k) & 1u)
            reg[byte] |= mask;
        else
            reg[byte] &= (uint8_t)~mask;
    }
}

static void sd_seal_crc7(uint8_t *reg16) { reg16[15] = (uint8_t)(sd_crc7(reg16, 15) << 1 | 1u); }

// CSD 2.0 (SDHC) or 1.0 (SDSC) for the image's size, rounded down to what the format can express.
static void sd_build_csd(SdCard *c) {
    uint8_t *r = c->csd;
    memset(r, 0, 16);
    sd_put_bits(r, 16, 103, 8, 0x32);  // TRAN_SPEED: 25 MHz
    sd_put_bits(r, 16, 95, 12, 0x5B5); // CCC: classes 0, 2, 4, 5, 7, 8, 10
    sd_put_bits(r, 16, 83, 4, 9);      // READ_BL_LEN: 512
    sd_put_bits(r, 16, 46, 1, 1);      // ERASE_BLK_EN
    sd_put_bits(r, 16, 45, 7, 0x7F);   // SECTOR_SIZE: 128 blocks
    sd_put_bits(r, 16, 28, 3, 2);      // R2W_FACTOR: x4
    sd_put_bits(r, 16, 25, 4, 9);      // WRITE_BL_LEN: 512
    if (c->kind == SD_CARD_SDHC) {
        sd_put_bits(r, 16, 127, 2, 1);    // CSD_STRUCTURE 2.0
        sd_put_bits(r, 16, 119, 8, 0x0E); // TAAC: 1 ms
        sd_put_bits(r, 16, 69, 22, c->blocks / 1024u - 1u);
    } else {
        unsigned mult = 0;
        while (mult < 7 && (c->blocks >> (mult + 2)) > 4096u) mult++;
        sd_put_bits(r, 16, 119, 8, 0x26); // TAAC: 1.5 ms
        sd_put_bits(r, 16, 95, 12, 0x5F5);
        sd_put_bits(r, 16, 79, 1, 1);     // READ_BL_PARTIAL
        sd_put_bits(r, 16, 73, 12, (c->blocks >> (mult + 2)) - 1u);
        sd_put_bits(r, 16, 61, 12, 0xDB6); // VDD_R/W_CURR_MIN/MAX
        sd_put_bits(r, 16, 49, 3, mult);  // C_SIZE_MULT
    }
    sd_seal_crc7(r);
}

static void sd_build_registers(SdCard *c) {
    sd_build_csd(c);
    uint8_t *id = c->cid;
    memset(id, 0, 16);
    id[0] = 0x4C; // MID (not a registered manufacturer)
    memcpy(id + 1, "LF", 2);
    memcpy(id + 3, "EMUSD", 5);
    id[8] = 0x10; // PRV 1.0
    id[9] = 0x00, id[10] = 0x00, id[11] = 0x00, id[12] = 0x01; // PSN
    sd_put_bits(id, 16, 19, 8, 24);                              // MDT year: 2024
    sd_put_bits(id, 16, 11, 4, 1);                               // MDT month: January
    sd_seal_crc7(id);
    memset(c->scr, 0, sizeof c->scr);
    c->scr[0] = 0x02;                                 // SCR 1.0, SD spec 2.00
    c->scr[1] = c->kind == SD_CARD_SDHC ? 0x35 : 0x25; // security 3 (SDHC) or 2, bus widths 1 and 4
    c->scr[2] = 0x80;                                 // SD_SPEC3
    memset(c->sd_status, 0, sizeof c->sd_status);
    c->sd_status[8] = 0x02;  // SPEED_CLASS 4
    c->sd_status[10] = 0x90; // AU_SIZE 4 MB
}

// ---- state ----------------------------------------------------------------------------------------------------------

// What CMD0 resets.
static void sd_software_reset(SdCard *c) {
    c->ready = 0;
    c->polls = 0;
    c->cmd8_ok = 0;
    c->crc_on = 0;
    c->app_cmd = 0;
    c->status2 = 0;
    c->erase_set = 0;
    c->wr_good = 0;
    c->block_len = SD_BLOCK_BYTES;
}

// What a power loss resets: everything, including work in progress.
static void sd_power_reset(SdCard *c) {
    sd_software_reset(c);
    c->pending = SD_PG_NONE;
    c->phase = SD_PH_IDLE;
    c->frame_len = 0;
    c->stop_pending = 0;
    c->spi_mode = 0;
    c->deselected_bytes = 0;
    c->busy_bytes = 0;
    c->busy_until = 0;
}

static int sd_live(const SdCard *c) { return c != NULL && c->powered && c->fault != SD_FAULT_REMOVED; }

static void sd_zero_blocks(SdCard *c, uint64_t first, uint64_t last) {
    const uint64_t chunk = sizeof sd_zeros / SD_BLOCK_BYTES;
    for (uint64_t b = first; b <= last; b += chunk) {
        uint64_t n = last - b + 1 < chunk ? last - b + 1 : chunk;
        size_t bytes = (size_t)(n * SD_BLOCK_BYTES);
        if (pwrite(c->fd, sd_zeros, bytes, (off_t)(b * SD_BLOCK_BYTES)) != (ssize_t)bytes)
            c->io_error = errno ? errno : EIO;
    }
}

// Finish the programming in progress: the block (or erase) reaches the image file.
static void sd_commit(SdCard *c) {
    if (c->pending == SD_PG_BLOCK) {
        ssize_t n = pwrite(c->fd, c->wr_buf, SD_BLOCK_BYTES, (off_t)(c->pg_block * SD_BLOCK_BYTES));
        if (n == (ssize_t)SD_BLOCK_BYTES) {
            c->blocks_written++;
            c->wr_good++;
        } else {
            c->io_error = n < 0 ? errno : EIO;
        }
    } else if (c->pending == SD_PG_ERASE) {
        sd_zero_blocks(c, c->pg_block, c->pg_end);
    }
    c->pending = SD_PG_NONE;
}

// Bring the card's clock to cycle; programming whose busy time has passed is committed.
static inline void sd_settle(SdCard *c, uint64_t cycle) {
    if (cycle > c->now) c->now = cycle;
    if (c->pending != SD_PG_NONE && cycle >= c->busy_until) sd_commit(c);
}

static uint64_t sd_add_sat(uint64_t a, uint64_t b) { return a > SD_NEVER - b ? SD_NEVER : a + b; }

// ---- responses ------------------------------------------------------------------------------------------------------

static void sd_respond(SdCard *c, const uint8_t *bytes, uint8_t n, uint8_t next) {
    memcpy(c->resp, bytes, n);
    c->resp_len = n;
    c->resp_pos = 0;
    c->resp_delay = c->ncr_bytes;
    c->resp_next = next;
    c->phase = SD_PH_RESP;
}

static void sd_respond_r1(SdCard *c, uint8_t r1) { sd_respond(c, &r1, 1, SD_PH_IDLE); }

// A response followed by busy (R1b, the data response token, the byte after a stop token); busy starts when the
// last response byte is clocked out (or at deselect) and lasts busy_len cycles and at least min_bytes bytes.
static void sd_respond_busy(SdCard *c, uint8_t byte, uint8_t delay, uint64_t busy_len, uint8_t min_bytes,
                            uint8_t after) {
    sd_respond(c, &byte, 1, SD_PH_BUSY);
    c->resp_delay = delay;
    c->busy_len = busy_len;
    c->busy_bytes = min_bytes;
    c->after_busy = after;
    c->busy_until = SD_NEVER;
}

static void sd_finish_resp(SdCard *c, uint64_t cycle) {
    c->phase = c->resp_next;
    if (c->phase == SD_PH_BUSY) c->busy_until = sd_add_sat(cycle, c->busy_len);
}

// Load the next read unit (one syscall per block) with its token and CRC, or the error token that ends the stream.
static void sd_load_unit(SdCard *c, uint64_t cycle) {
    c->rd_pos = 0;
    c->rd_delay = c->access_bytes;
    c->rd_ready_at = sd_add_sat(cycle, c->access_cycles);
    c->rd_error = 1;
    c->rd_len = 1;
    if (c->rd_offset + c->rd_unit > c->capacity_bytes) {
        c->rd_buf[0] = SD_ERROR_TOKEN_OUT_OF_RANGE;
        c->status2 |= SD_R2_OUT_OF_RANGE;
        return;
    }
    ssize_t n = pread(c->fd, c->rd_buf + 1, c->rd_unit, (off_t)c->rd_offset);
    if (n != (ssize_t)c->rd_unit) {
        c->io_error = n < 0 ? errno : EIO;
        c->rd_buf[0] = SD_ERROR_TOKEN_ERROR;
        c->status2 |= SD_R2_ERROR;
        return;
    }
    uint16_t crc = sd_crc16(c, c->rd_buf + 1, c->rd_unit);
    c->rd_buf[0] = SD_TOKEN_START;
    c->rd_buf[1 + c->rd_unit] = (uint8_t)(crc >> 8);
    c->rd_buf[2 + c->rd_unit] = (uint8_t)crc;
    c->rd_len = (uint16_t)(c->rd_unit + 3);
    c->rd_error = 0;
}

// Answer r1 and then stream data units from offset (CMD17/18).
static void sd_start_read(SdCard *c, uint8_t r1, uint64_t offset, uint32_t unit, int multi, uint64_t cycle) {
    c->rd_offset = offset;
    c->rd_unit = unit;
    c->rd_multi = (uint8_t)multi;
    c->rd_counts = 1;
    sd_load_unit(c, cycle);
    sd_respond(c, &r1, 1, SD_PH_READ);
}

// Answer with resp (R1 or R2) and then send a register as one data block.
static void sd_start_register(SdCard *c, const uint8_t *resp, uint8_t resp_len, const uint8_t *reg, uint16_t len) {
    c->rd_buf[0] = SD_TOKEN_START;
    memcpy(c->rd_buf + 1, reg, len);
    uint16_t crc = sd_crc16(c, reg, len);
    c->rd_buf[1 + len] = (uint8_t)(crc >> 8);
    c->rd_buf[2 + len] = (uint8_t)crc;
    c->rd_len = (uint16_t)(len + 3);
    c->rd_pos = 0;
    c->rd_delay = c->ncr_bytes; // NCX
    c->rd_ready_at = 0;
    c->rd_multi = 0;
    c->rd_counts = 0;
    c->rd_error = 0;
    sd_respond(c, resp, resp_len, SD_PH_READ);
}

// ---- commands -------------------------------------------------------------------------------------------------------

// Byte offset and length of a read at arg, or the R1 error bits.
static uint8_t sd_read_address(const SdCard *c, uint32_t arg, uint64_t *offset, uint32_t *len) {
    if (c->kind == SD_CARD_SDHC) {
        if (arg >= c->blocks) return SD_R1_PARAMETER;
        *offset = (uint64_t)arg * SD_BLOCK_BYTES;
        *len = SD_BLOCK_BYTES;
        return 0;
    }
    if ((uint64_t)arg + c->block_len > c->capacity_bytes) return SD_R1_PARAMETER;
    if (arg % SD_BLOCK_BYTES + c->block_len > SD_BLOCK_BYTES) return SD_R1_ADDRESS; // READ_BLK_MISALIGN = 0
    *offset = arg;
    *len = c->block_len;
    return 0;
}

// Block index of a write at arg, or the R1 error bits (the FULL fault's limit included).
static uint8_t sd_write_address(const SdCard *c, uint32_t arg, uint64_t *block) {
    uint64_t b = arg;
    if (c->kind == SD_CARD_SDSC) {
        if (c->block_len != SD_BLOCK_BYTES) return SD_R1_PARAMETER; // WRITE_BL_PARTIAL = 0
        if (arg % SD_BLOCK_BYTES) return SD_R1_ADDRESS;
        b = arg / SD_BLOCK_BYTES;
    }
    if (b >= c->blocks) return SD_R1_PARAMETER;
    if (c->fault == SD_FAULT_FULL && b >= c->limit_block) return SD_R1_PARAMETER;
    *block = b;
    return 0;
}

static uint32_t sd_erase_block(const SdCard *c, uint32_t arg) {
    return c->kind == SD_CARD_SDHC ? arg : arg / SD_BLOCK_BYTES;
}

// ACMD41 and CMD1: the card leaves idle after init_polls calls (an SDHC card only after CMD8 and with HCS set).
static void sd_op_cond(SdCard *c, uint32_t arg) {
    if (c->ready) {
        sd_respond_r1(c, 0);
        return;
    }
    if (c->kind == SD_CARD_SDHC && (!c->cmd8_ok || !(arg & SD_HCS))) {
        sd_respond_r1(c, SD_R1_IDLE); // busy forever, as the spec says for a host without high-capacity support
        return;
    }
    if (c->polls < c->init_polls) {
        c->polls++;
        sd_respond_r1(c, SD_R1_IDLE);
        return;
    }
    c->ready = 1;
    sd_respond_r1(c, 0);
}

static void sd_start_write(SdCard *c, uint32_t arg, int multi) {
    uint64_t block = 0;
    uint8_t err = sd_write_address(c, arg, &block);
    if (err) {
        sd_respond_r1(c, err);
        return;
    }
    c->wr_block = block;
    c->wr_multi = (uint8_t)multi;
    c->wr_good = 0;
    sd_respond(c, (const uint8_t[]){0x00}, 1, SD_PH_WRITE_WAIT);
}

// Application commands (after CMD55); 0 when cmd is not one, so it runs as the standard command.
static int sd_execute_app(SdCard *c, unsigned cmd, uint32_t arg, uint8_t r1) {
    switch (cmd) {
    case 41:
        sd_op_cond(c, arg);
        return 1;
    case 13:
    case 22:
    case 23:
    case 42:
    case 51:
        break;
    default:
        return 0;
    }
    if (!c->ready) {
        sd_respond_r1(c, r1 | SD_R1_ILLEGAL);
        return 1;
    }
    if (cmd == 13) {
        uint8_t r2[2] = {r1, c->status2};
        c->status2 = 0;
        sd_start_register(c, r2, 2, c->sd_status, sizeof c->sd_status);
    } else if (cmd == 22) {
        uint32_t w = c->wr_good;
        uint8_t n[4] = {(uint8_t)(w >> 24), (uint8_t)(w >> 16), (uint8_t)(w >> 8), (uint8_t)w};
        sd_start_register(c, &r1, 1, n, 4);
    } else if (cmd == 51) {
        sd_start_register(c, &r1, 1, c->scr, sizeof c->scr);
    } else {
        sd_respond_r1(c, r1); // ACMD23 (pre-erase count, a hint) and ACMD42 (card-detect pull-up) are accepted
    }
    return 1;
}

// Run the command in c->frame; in_data is set when it arrived during a read stream (which it ends).
static void sd_execute(SdCard *c, int in_data, uint64_t cycle) {
    const uint8_t *f = c->frame;
    unsigned cmd = f[0] & 0x3Fu;
    uint32_t arg = (uint32_t)f[1] << 24 | (uint32_t)f[2] << 16 | (uint32_t)f[3] << 8 | f[4];
    int crc_ok = sd_crc7(f, 5) == (f[5] >> 1);
    if (!c->spi_mode) {
        // Still in SD mode: only a CMD0 with a valid CRC, after the power-up clocks, gets an (SPI) answer.
        if (cmd == 0 && crc_ok && c->deselected_bytes >= c->power_up_bytes) {
            c->spi_mode = 1;
            sd_software_reset(c);
            c->commands++;
            sd_respond_r1(c, SD_R1_IDLE);
        }
        return;
    }
    c->commands++;
    int app = c->app_cmd;
    c->app_cmd = 0;
    uint8_t r1 = c->ready ? 0 : SD_R1_IDLE;
    if ((c->crc_on || cmd == 8) && !crc_ok) {
        sd_respond_r1(c, r1 | SD_R1_CRC_ERROR);
        return;
    }
    if (in_data && cmd == 12) {
        sd_respond_busy(c, r1, c->ncr_bytes, c->stop_busy_cycles, 1, SD_PH_IDLE);
        return;
    }
    if (in_data && cmd != 0 && cmd != 13) {
        sd_respond_r1(c, r1 | SD_R1_ILLEGAL); // only CMD0, CMD12 and CMD13 are legal in the data state
        return;
    }
    if (app && sd_execute_app(c, cmd, arg, r1)) return;
    if (!c->ready && cmd != 0 && cmd != 1 && cmd != 8 && cmd != 13 && cmd != 55 && cmd != 58 && cmd != 59) {
        sd_respond_r1(c, r1 | SD_R1_ILLEGAL);
        return;
    }
    uint64_t offset = 0, block = 0;
    uint32_t unit = 0;
    uint8_t err;
    switch (cmd) {
    case 0:
        sd_software_reset(c);
        sd_respond_r1(c, SD_R1_IDLE);
        return;
    case 1:
        sd_op_cond(c, arg);
        return;
    case 8:
        if (c->ready) break;
        {
            uint8_t vhs = (uint8_t)((arg >> 8) & 0x0Fu);
            c->cmd8_ok = vhs == 1;
            uint8_t r7[5] = {r1, 0x00, 0x00, (uint8_t)(vhs == 1 ? 0x01 : 0x00), (uint8_t)arg};
            sd_respond(c, r7, 5, SD_PH_IDLE);
        }
        return;
    case 9:
        sd_start_register(c, &r1, 1, c->csd, 16);
        return;
    case 10:
        sd_start_register(c, &r1, 1, c->cid, 16);
        return;
    case 13: {
        uint8_t r2[2] = {r1, c->status2};
        c->status2 = 0;
        sd_respond(c, r2, 2, SD_PH_IDLE);
        return;
    }
    case 16:
        if (arg == SD_BLOCK_BYTES || (c->kind == SD_CARD_SDSC && arg >= 1 && arg <= SD_BLOCK_BYTES)) {
            c->block_len = arg;
            sd_respond_r1(c, r1);
        } else {
            sd_respond_r1(c, r1 | SD_R1_PARAMETER);
        }
        return;
    case 17:
    case 18:
        err = sd_read_address(c, arg, &offset, &unit);
        if (err)
            sd_respond_r1(c, r1 | err);
        else
            sd_start_read(c, r1, offset, unit, cmd == 18, cycle);
        return;
    case 24:
    case 25:
        sd_start_write(c, arg, cmd == 25);
        return;
    case 32:
    case 33:
        block = sd_erase_block(c, arg);
        if (block >= c->blocks) {
            c->status2 |= SD_R2_OUT_OF_RANGE;
            sd_respond_r1(c, r1 | SD_R1_PARAMETER);
            return;
        }
        if (cmd == 32) {
            c->erase_start = (uint32_t)block;
            c->erase_set = 1;
        } else if (c->erase_set & 1u) {
            c->erase_end = (uint32_t)block;
            c->erase_set |= 2;
        } else {
            sd_respond_r1(c, r1 | SD_R1_ERASE_SEQ);
            return;
        }
        sd_respond_r1(c, r1);
        return;
    case 38:
        if (c->erase_set != 3) {
            sd_respond_r1(c, r1 | SD_R1_ERASE_SEQ);
        } else if (c->erase_start > c->erase_end) {
            c->status2 |= SD_R2_ERASE_PARAM;
            sd_respond_r1(c, r1 | SD_R1_PARAMETER);
        } else {
            sd_respond_busy(c, r1, c->ncr_bytes, c->busy_cycles, 1, SD_PH_IDLE);
            c->pending = SD_PG_ERASE;
            c->pg_block = c->erase_start;
            c->pg_end = c->erase_end;
        }
        c->erase_set = 0;
        return;
    case 55:
        c->app_cmd = 1;
        sd_respond_r1(c, r1);
        return;
    case 58: {
        uint32_t ocr = SD_OCR_VOLTAGES;
        if (c->ready) ocr |= SD_OCR_READY | (c->kind == SD_CARD_SDHC ? SD_OCR_CCS : 0);
        uint8_t r3[5] = {r1, (uint8_t)(ocr >> 24), (uint8_t)(ocr >> 16), (uint8_t)(ocr >> 8), (uint8_t)ocr};
        sd_respond(c, r3, 5, SD_PH_IDLE);
        return;
    }
    case 59:
        c->crc_on = (uint8_t)(arg & 1u);
        sd_respond_r1(c, r1);
        return;
    default:
        break;
    }
    sd_respond_r1(c, r1 | SD_R1_ILLEGAL);
}

// Collect command bytes from MOSI; 1 when a whole frame is in c->frame.
static inline int sd_rx_command(SdCard *c, uint8_t mosi) {
    if (c->frame_len == 0 && (mosi & 0xC0u) != 0x40u) return 0;
    c->frame[c->frame_len++] = mosi;
    if (c->frame_len < SD_FRAME_BYTES) return 0;
    c->frame_len = 0;
    return 1;
}

// splitmix64: the stall generator's next 64 bits (the same sequence for the same seed on every machine).
static uint64_t sd_stall_random(SdCard *c) {
    uint64_t z = (c->stall_rng += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

// The busy time of the data block just taken: busy_cycles, or a stall's length when the pattern picks this block.
static uint64_t sd_block_busy(SdCard *c) {
    uint64_t n = ++c->data_blocks;
    uint64_t stall = c->stall_next;
    c->stall_next = 0;
    if (c->stall_every && n % c->stall_every == 0 && c->stall_cycles > stall) stall = c->stall_cycles;
    if (c->stall_chance && (uint32_t)(sd_stall_random(c) >> 32) < c->stall_chance && c->stall_cycles > stall)
        stall = c->stall_cycles;
    if (stall == 0) return c->busy_cycles;
    c->stalls++;
    c->last_stall_cycle = c->now;
    return stall > c->busy_cycles ? stall : c->busy_cycles;
}

// A written block and its CRC are in: answer with the data response token, then program it during busy.
static void sd_block_received(SdCard *c) {
    uint64_t block = c->wr_block++;
    uint8_t after = c->wr_multi ? SD_PH_WRITE_WAIT : SD_PH_IDLE;
    uint8_t token;
    uint16_t sent_crc = (uint16_t)(c->wr_buf[SD_BLOCK_BYTES] << 8 | c->wr_buf[SD_BLOCK_BYTES + 1]);
    if (c->crc_on && sd_crc16(c, c->wr_buf, SD_BLOCK_BYTES) != sent_crc) {
        sd_respond(c, (const uint8_t[]){SD_DATA_CRC_ERROR}, 1, after);
        c->resp_delay = 0;
        return;
    }
    if (c->fault == SD_FAULT_WRITE_ERROR) {
        token = SD_DATA_WRITE_ERROR;
        c->status2 |= SD_R2_ERROR;
    } else if (block >= c->blocks || (c->fault == SD_FAULT_FULL && block >= c->limit_block)) {
        token = SD_DATA_WRITE_ERROR;
        c->status2 |= SD_R2_OUT_OF_RANGE;
    } else {
        token = SD_DATA_ACCEPTED;
    }
    sd_respond_busy(c, token, 0, token == SD_DATA_ACCEPTED ? sd_block_busy(c) : c->busy_cycles, 0, after);
    if (token == SD_DATA_ACCEPTED) {
        c->pending = SD_PG_BLOCK;
        c->pg_block = block;
    }
}

// Next byte of the read stream: access delay, token, data, CRC; then the next block (CMD18) or the end.
static inline uint8_t sd_read_byte(SdCard *c, uint64_t cycle) {
    if (c->rd_pos == 0 && (c->rd_delay || cycle < c->rd_ready_at)) {
        if (c->rd_delay) c->rd_delay--;
        return 0xFF;
    }
    if (c->rd_pos >= c->rd_len) return 0xFF; // after an error token: waiting for CMD12
    uint8_t b = c->rd_buf[c->rd_pos++];
    if (c->rd_pos < c->rd_len) return b;
    if (c->rd_error) {
        if (!c->rd_multi) c->phase = SD_PH_IDLE;
        return b;
    }
    if (c->rd_counts) c->blocks_read++;
    if (!c->rd_multi) {
        c->phase = SD_PH_IDLE;
        return b;
    }
    c->rd_offset += c->rd_unit;
    sd_load_unit(c, cycle);
    return b;
}

// ---- bus ------------------------------------------------------------------------------------------------------------

uint8_t sd_card_exchange(SdCard *c, uint8_t mosi, uint64_t cycle) {
    if (!sd_live(c)) return 0xFF;
    sd_settle(c, cycle);
    if (!c->selected) {
        if (c->deselected_bytes < UINT32_MAX) c->deselected_bytes++;
        return 0xFF;
    }
    uint8_t out = 0xFF;
    switch (c->phase) {
    case SD_PH_BUSY:
        if (c->busy_bytes || cycle < c->busy_until) {
            if (c->busy_bytes) c->busy_bytes--;
            return 0x00; // MOSI is ignored: a busy card rejects commands
        }
        c->phase = c->after_busy;
        if (c->phase == SD_PH_WRITE_WAIT) goto write_wait;
        /* fall through */
    case SD_PH_IDLE:
        if (sd_rx_command(c, mosi)) sd_execute(c, 0, cycle);
        return 0xFF;
    case SD_PH_RESP: {
        int plain = c->resp_next == SD_PH_IDLE; // other responses lead into a data phase or busy
        if (c->resp_delay) {
            c->resp_delay--;
        } else {
            out = c->resp[c->resp_pos++];
            if (c->resp_pos >= c->resp_len) sd_finish_resp(c, cycle);
        }
        if (plain && sd_rx_command(c, mosi)) sd_execute(c, 0, cycle);
        return out;
    }
    case SD_PH_READ:
        out = sd_read_byte(c, cycle);
        if (c->stop_pending) {
            c->stop_pending = 0; // this byte was the stuff byte
            sd_execute(c, 1, cycle);
        } else if (sd_rx_command(c, mosi)) {
            if (c->phase == SD_PH_READ)
                c->stop_pending = 1;
            else
                sd_execute(c, 0, cycle);
        }
        return out;
    case SD_PH_WRITE_WAIT:
    write_wait:
        if ((mosi & 0xC0u) == 0x40u) { // a command instead of a token abandons the write
            c->phase = SD_PH_IDLE;
            sd_rx_command(c, mosi);
        } else if (mosi == (c->wr_multi ? SD_TOKEN_MULTI_WRITE : SD_TOKEN_START)) {
            c->phase = SD_PH_WRITE_DATA;
            c->wr_pos = 0;
        } else if (c->wr_multi && mosi == SD_TOKEN_STOP) {
            sd_respond_busy(c, 0xFF, 0, c->stop_busy_cycles, 1, SD_PH_IDLE); // one byte (NBR), then busy
        }
        return 0xFF;
    case SD_PH_WRITE_DATA:
        c->wr_buf[c->wr_pos++] = mosi;
        if (c->wr_pos == SD_WRITE_BYTES) sd_block_received(c);
        return 0xFF;
    default:
        return 0xFF;
    }
}

void sd_card_select(SdCard *c, int selected, uint64_t cycle) {
    if (c == NULL) return;
    selected = selected != 0;
    if (!sd_live(c)) {
        c->selected = (uint8_t)selected;
        return;
    }
    sd_settle(c, cycle);
    if (selected == c->selected) return;
    c->selected = (uint8_t)selected;
    if (selected) return;
    // Deselect: a half-received command or block is dropped; busy, and a multi-block session between blocks, go on.
    c->frame_len = 0;
    switch (c->phase) {
    case SD_PH_RESP:
        if (c->resp_next == SD_PH_BUSY)
            sd_finish_resp(c, cycle);
        else if (c->resp_next == SD_PH_READ)
            c->phase = c->rd_multi ? SD_PH_READ : SD_PH_IDLE;
        else
            c->phase = c->resp_next;
        break;
    case SD_PH_READ:
        if (c->stop_pending || !c->rd_multi || (c->rd_pos != 0 && c->rd_pos < c->rd_len)) c->phase = SD_PH_IDLE;
        c->stop_pending = 0;
        break;
    case SD_PH_WRITE_DATA:
        c->phase = SD_PH_IDLE;
        break;
    case SD_PH_BUSY:
        c->busy_bytes = 0;
        break;
    default:
        break;
    }
}

// ---- lifecycle and knobs --------------------------------------------------------------------------------------------

static void sd_set_err(char *err, size_t err_len, const char *fmt, const char *path, const char *detail) {
    if (err != NULL && err_len > 0) snprintf(err, err_len, fmt, path, detail);
}

SdCard *sd_card_open_kind(const char *image_path, int kind, char *err, size_t err_len) {
    if (err != NULL && err_len > 0) err[0] = '\0';
    if (image_path == NULL) {
        sd_set_err(err, err_len, "sd_card: %s%s", "no image path", "");
        return NULL;
    }
    if (kind != SD_CARD_SDHC && kind != SD_CARD_SDSC) {
        sd_set_err(err, err_len, "sd_card: %s: %s", image_path, "unknown card kind");
        return NULL;
    }
    int fd = open(image_path, O_RDWR | O_CLOEXEC);
    if (fd < 0) {
        sd_set_err(err, err_len, "sd_card: cannot open the image %s: %s", image_path, strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fd, &st) != 0) {
        sd_set_err(err, err_len, "sd_card: cannot stat the image %s: %s", image_path, strerror(errno));
        close(fd);
        return NULL;
    }
    uint64_t size = (uint64_t)st.st_size;
    const char *bad = NULL;
    if (!S_ISREG(st.st_mode))
        bad = "not a regular file";
    else if (size == 0 || size % SD_BLOCK_BYTES)
        bad = "its size is not a positive multiple of 512 bytes";
    else if (size / SD_BLOCK_BYTES > UINT32_MAX)
        bad = "larger than 2 TiB";
    else if (kind == SD_CARD_SDHC && size / SD_BLOCK_BYTES < SD_SDHC_MIN_BLOCKS)
        bad = "an SDHC image needs at least 1024 blocks (512 KiB)";
    else if (kind == SD_CARD_SDSC && size / SD_BLOCK_BYTES > SD_SDSC_MAX_BLOCKS)
        bad = "an SDSC image holds at most 1 GiB";
    else if (kind == SD_CARD_SDSC && size / SD_BLOCK_BYTES < 4)
        bad = "an SDSC image needs at least 4 blocks";
    if (bad != NULL) {
        sd_set_err(err, err_len, "sd_card: bad image %s: %s", image_path, bad);
        close(fd);
        return NULL;
    }
    SdCard *c = calloc(1, sizeof *c);
    if (c == NULL) {
        sd_set_err(err, err_len, "sd_card: %s: %s", image_path, "out of memory");
        close(fd);
        return NULL;
    }
    c->fd = fd;
    c->kind = kind;
    c->blocks = (uint32_t)(size / SD_BLOCK_BYTES);
    c->capacity_bytes = size;
    c->ncr_bytes = 1;
    c->access_bytes = 1;
    c->init_polls = 2;
    c->power_up_bytes = 10;
    c->powered = 1;
    sd_crc16_init(c->crc16_table);
    sd_build_registers(c);
    sd_power_reset(c);
    return c;
}

SdCard *sd_card_open(const char *image_path, char *err, size_t err_len) {
    return sd_card_open_kind(image_path, SD_CARD_SDHC, err, err_len);
}

void sd_card_close(SdCard *c) {
    if (c == NULL) return;
    if (sd_live(c) && c->pending != SD_PG_NONE) sd_commit(c); // the emulation ends; the card keeps its power
    fdatasync(c->fd);
    close(c->fd);
    free(c);
}

int sd_card_flush(SdCard *c) {
    if (c == NULL) return -1;
    if (sd_live(c)) sd_settle(c, c->now);
    if (fdatasync(c->fd) != 0) c->io_error = errno;
    return c->io_error ? -1 : 0;
}

void sd_card_advance(SdCard *c, uint64_t cycle) {
    if (sd_live(c)) sd_settle(c, cycle);
}

void sd_card_set_busy_cycles(SdCard *c, uint64_t cycles) {
    if (c) c->busy_cycles = cycles;
}

void sd_card_set_stall(SdCard *c, uint64_t cycles, uint32_t every, double chance, uint64_t seed) {
    if (c == NULL) return;
    c->stall_cycles = cycles;
    c->stall_every = every;
    chance = chance < 0 ? 0 : chance;
    c->stall_chance = chance >= 1 ? UINT32_MAX : (uint32_t)(chance * 4294967296.0);
    c->stall_rng = seed;
}

void sd_card_stall_next(SdCard *c, uint64_t cycles) {
    if (c) c->stall_next = cycles;
}

void sd_card_set_fault(SdCard *c, int fault) {
    if (c == NULL || fault < SD_FAULT_NONE || fault > SD_FAULT_FULL || fault == c->fault) return;
    if (fault == SD_FAULT_REMOVED && c->powered) {
        sd_settle(c, c->now);
        sd_power_reset(c); // pulled out: it loses power, and what it was programming
    } else if (c->fault == SD_FAULT_REMOVED) {
        sd_power_reset(c); // a card inserted: it needs the power-up clocks and initialisation again
    }
    c->fault = fault;
}

void sd_card_set_limit_block(SdCard *c, uint32_t block) {
    if (c) c->limit_block = block;
}

void sd_card_power_off(SdCard *c) {
    if (c == NULL || !c->powered) return;
    if (c->fault != SD_FAULT_REMOVED) sd_settle(c, c->now);
    sd_power_reset(c);
    c->powered = 0;
}

void sd_card_power_on(SdCard *c) {
    if (c == NULL || c->powered) return;
    sd_power_reset(c);
    c->powered = 1;
}

void sd_card_set_ncr_bytes(SdCard *c, unsigned bytes) {
    if (c) c->ncr_bytes = (uint8_t)(bytes > SD_NCR_MAX_BYTES ? SD_NCR_MAX_BYTES : bytes);
}

void sd_card_set_access_bytes(SdCard *c, unsigned bytes) {
    if (c) c->access_bytes = (uint16_t)(bytes > UINT16_MAX ? UINT16_MAX : bytes);
}

void sd_card_set_access_cycles(SdCard *c, uint64_t cycles) {
    if (c) c->access_cycles = cycles;
}

void sd_card_set_stop_busy_cycles(SdCard *c, uint64_t cycles) {
    if (c) c->stop_busy_cycles = cycles;
}

void sd_card_set_init_polls(SdCard *c, unsigned polls) {
    if (c) c->init_polls = polls;
}

void sd_card_set_power_up_bytes(SdCard *c, unsigned bytes) {
    if (c) c->power_up_bytes = bytes;
}

uint32_t sd_card_capacity_blocks(const SdCard *c) { return c ? c->blocks : 0; }
uint64_t sd_card_blocks_written(const SdCard *c) { return c ? c->blocks_written : 0; }
uint64_t sd_card_blocks_read(const SdCard *c) { return c ? c->blocks_read : 0; }
uint64_t sd_card_commands(const SdCard *c) { return c ? c->commands : 0; }
uint64_t sd_card_stalls(const SdCard *c) { return c ? c->stalls : 0; }
uint64_t sd_card_last_stall_cycle(const SdCard *c) { return c ? c->last_stall_cycle : 0; }
