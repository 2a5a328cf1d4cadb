// sd_card: an SD card in SPI mode, backed by a disk image file, for the emulated logger.
// The bridge calls sd_card_select() when the card's chip-select pin changes and sd_card_exchange() for every SPI
// byte the master clocks while the card is selected; the card answers in the same transfer, as a real card does.
// Bytes clocked while the card is deselected should be passed too (the card answers 0xFF): after power-on the card
// counts them, and ignores CMD0 until it has seen sd_card_set_power_up_bytes() of them (74 clocks = 10 bytes).
// "cycle" is any non-decreasing emulated clock (the bridge's CPU cycles); busy and access times use the same unit.
#ifndef LANDFISH_SD_CARD_H
#define LANDFISH_SD_CARD_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct SdCard SdCard;

// Faults a test injects (sd_card_set_fault); each mimics what a real card does in SPI mode.
enum {
    SD_FAULT_NONE = 0,
    SD_FAULT_REMOVED = 1,      // no card in the socket: MISO floats high (0xFF) to every byte
    SD_FAULT_WRITE_ERROR = 2,  // every data block written gets the "write error" data response (0x0D)
    SD_FAULT_FULL = 3,         // writes at or beyond sd_card_set_limit_block() fail with an address error
};

// Open an image file (its size, a multiple of 512 bytes, is the card's capacity); NULL and a message on failure.
SdCard *sd_card_open(const char *image_path, char *err, size_t err_len);
void sd_card_close(SdCard *card);  // flushes every written block to the image first

// The bus: chip select (1 = selected, CS low) and one byte each way at the given emulated cycle.
void sd_card_select(SdCard *card, int selected, uint64_t cycle);
uint8_t sd_card_exchange(SdCard *card, uint8_t mosi, uint64_t cycle);

// Timing: the card is busy (MISO holds 0x00) for this many cycles after each block it programs.
void sd_card_set_busy_cycles(SdCard *card, uint64_t cycles);
void sd_card_set_fault(SdCard *card, int fault);
void sd_card_set_limit_block(SdCard *card, uint32_t block);
// Power cut: everything the card was programming is lost; the card stops answering until sd_card_power_on().
void sd_card_power_off(SdCard *card);
void sd_card_power_on(SdCard *card);
int sd_card_flush(SdCard *card);  // write the cached image back to the file; 0 on success

// ---- extensions (beyond the original contract) ----

// How the calls above behave in this model:
// - A block reaches the image file (pwrite) when its busy time ends, seen at the next call with a later cycle
//   (exchange, select, advance, flush); a power cut or removal before then loses it. sd_card_flush() fdatasyncs
//   the blocks already finished; sd_card_close() also commits a block still programming. Busy defaults to 0 cycles.
// - SD_FAULT_REMOVED pulls the card (it loses power and what it was programming); clearing it inserts a fresh
//   card, which needs the power-up clocks and initialisation again, as after sd_card_power_on().
// - SD_FAULT_FULL's limit defaults to block 0 (nothing can be written); its errors are R1 0x40 on CMD24/CMD25 at
//   or beyond the limit, or data response 0x0D for the first block of a CMD25 run that reaches it.
// - Deselecting drops a half-received command or data block (a CMD25 run ends there) and a read in mid-block;
//   busy, a CMD25 run waiting for its next token, and a CMD18 stream between blocks carry on (SdFat style).

// Card kinds for sd_card_open_kind(); sd_card_open() opens an SDHC card.
enum {
    SD_CARD_SDHC = 0,  // block addressed (OCR CCS = 1), CSD 2.0; the image holds at least 1024 blocks (512 KiB)
    SD_CARD_SDSC = 1,  // byte addressed (CCS = 0), CSD 1.0, CMD16 block lengths 1..512 for reads; at most 1 GiB
};
SdCard *sd_card_open_kind(const char *image_path, int kind, char *err, size_t err_len);
uint32_t sd_card_capacity_blocks(const SdCard *card);  // the image's size in 512-byte blocks

// Time passes with no bus activity: a block whose busy time has ended by cycle is committed to the image.
void sd_card_advance(SdCard *card, uint64_t cycle);

// Timing and behaviour knobs; each takes effect from the next command or data block.
void sd_card_set_ncr_bytes(SdCard *card, unsigned bytes);         // 0xFF bytes before each response, 0..8 (default 1)
void sd_card_set_access_bytes(SdCard *card, unsigned bytes);      // 0xFF bytes before each read data token (default 1)
void sd_card_set_access_cycles(SdCard *card, uint64_t cycles);    // and no token sooner than this after the command
                                                                  // or the previous block's CRC (default 0)
void sd_card_set_stop_busy_cycles(SdCard *card, uint64_t cycles); // busy after CMD12 or a stop token (default 0:
                                                                  // one busy byte only)
void sd_card_set_init_polls(SdCard *card, unsigned polls);        // ACMD41/CMD1 calls answered "idle" (default 2)
void sd_card_set_power_up_bytes(SdCard *card, unsigned bytes);    // deselected bytes needed before CMD0 (default 10)

// Stalls: a data block's busy (after its data response "accepted", CMD24 or CMD25) lasts `cycles` instead of the
// busy time when the pattern picks it: every `every`-th data block the card takes (0: none), and each block with
// probability `chance` from a generator seeded with `seed` (the same blocks on every run). sd_card_stall_next() makes
// the next data block stall for `cycles` whatever the pattern. A stall shorter than the busy time changes nothing.
void sd_card_set_stall(SdCard *card, uint64_t cycles, uint32_t every, double chance, uint64_t seed);
void sd_card_stall_next(SdCard *card, uint64_t cycles);

// Counters for tests and benchmarks.
uint64_t sd_card_blocks_written(const SdCard *card);
uint64_t sd_card_blocks_read(const SdCard *card);
uint64_t sd_card_commands(const SdCard *card);
uint64_t sd_card_stalls(const SdCard *card);            // data blocks that stalled
uint64_t sd_card_last_stall_cycle(const SdCard *card);  // the card's clock when the last stall began (its data
                                                        // response went out then or within a byte)

#ifdef __cplusplus
}
#endif

#endif
