// RedBoard hardware layer of the tail drive: pins, motor PWM, encoder interrupts, control tick, RUN line, EEPROM.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "proto_line.h"  // ProtoLineLoss

// Pin map (reference rig, docs/wiring.md): encoder A/B on INT0/INT1, VNH5019 PWM on OC1A,
// INA/INB direction, RUN output to the logger, status LED.
#define DRIVE_HW_PIN_ENC_A 2    // PD2, INT0
#define DRIVE_HW_PIN_ENC_B 3    // PD3, INT1
#define DRIVE_HW_PIN_RUN 4      // PD4, high while the gait runs
#define DRIVE_HW_PIN_INA 7      // PD7
#define DRIVE_HW_PIN_INB 8      // PB0
#define DRIVE_HW_PIN_PWM 9      // PB1, OC1A, 20 kHz fast PWM
#define DRIVE_HW_PIN_LED 13     // PB5
#define DRIVE_HW_PIN_BUSY 5     // PD5, high during each control step (for timing measurements)

// Port bit of an Arduino pin number on the RedBoard: D0-D7 are PD0-PD7, D8-D13 are PB0-PB5.
#define DRIVE_HW_BIT(pin) ((uint8_t)(1u << ((pin) & 7)))

#define DRIVE_HW_PWM_TOP 799    // 16 MHz / (1 + 799) = 20 kHz, within the VNH5019's limit
#define DRIVE_HW_TICK_HZ 1000   // control rate from Timer2 in CTC mode

// Configure pins, Timer1 PWM, Timer2 tick and the encoder interrupts; the motor starts off.
void drive_hw_init(void);

// Apply a signed duty (DRIVE_PID_DUTY_ONE = full): sign picks INA/INB, magnitude sets OC1A. 0 brakes to ground.
void drive_hw_set_duty(int16_t duty_q14);

// The motor encoder position in counts (4x decoding), read atomically.
int32_t drive_hw_encoder_counts(void);

// Shift the encoder's zero: the position becomes position - offset_counts, atomically.
void drive_hw_encoder_shift(int32_t offset_counts);

// Illegal quadrature transitions seen so far (both channels changed between interrupts).
uint16_t drive_hw_encoder_errors(void);

// Control ticks elapsed since start (1 kHz), read atomically.
uint32_t drive_hw_ticks(void);

// Mark the start and the end of a control step on the BUSY pin.
void drive_hw_set_busy(bool busy);

// Drive the RUN line to the logger.
void drive_hw_set_run(bool running);

// The VNH5019's current-sense output on A0 (ADC0, AVCC reference): the last 10-bit reading. Each call
// also starts the next conversion when the last one is done (104 us at the 125 kHz ADC clock), so one
// call per control tick gives one fresh reading per tick without waiting.
uint16_t drive_hw_current_raw(void);

// USART0 (the USB serial link), interrupt driven with a 128-byte receive ring and a 256-byte transmit ring; 8N1, U2X.
// A byte that finds the receive ring full is lost, and so is every byte after it until the loss is taken.
void drive_hw_uart_init(uint32_t baud);
// Queues bytes for sending; waits for room when the buffer is full (never call it from an ISR).
void drive_hw_uart_write(const uint8_t* data, size_t len);
// Bytes received and not yet read.
uint8_t drive_hw_uart_available(void);
// The next received byte; call only when drive_hw_uart_available() > 0.
uint8_t drive_hw_uart_read(void);
// Once the ring is read empty: the bytes lost after the last byte read (flags 0: none), for drive_app_gap; the ring
// keeps bytes again from here.
ProtoLineLoss drive_hw_uart_loss(void);

// Read and write the parameter image in EEPROM at address 0.
void drive_hw_eeprom_read(uint8_t* data, uint16_t len);
void drive_hw_eeprom_write(const uint8_t* data, uint16_t len);
