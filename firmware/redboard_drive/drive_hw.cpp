// RedBoard hardware layer: register-level set-up of Timer1 PWM, Timer2 tick, INT0/INT1 encoder decoding.
#include "drive_hw.h"

#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "drive_pid.h"
#include "proto_defs.h"  // PROTO_RX_WINDOW
#include "quad_decoder.h"

// Port bits of the pins (drive_hw.h); each pin's port is checked here.
#define DRIVE_HW_ENC_A_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_ENC_A)
#define DRIVE_HW_ENC_B_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_ENC_B)
#define DRIVE_HW_RUN_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_RUN)
#define DRIVE_HW_BUSY_BIT _BV(DRIVE_HW_PIN_BUSY)   // PD5
#define DRIVE_HW_INA_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_INA)
#define DRIVE_HW_INB_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_INB)
#define DRIVE_HW_PWM_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_PWM)
#define DRIVE_HW_LED_BIT DRIVE_HW_BIT(DRIVE_HW_PIN_LED)
static_assert(DRIVE_HW_PIN_ENC_A == 2 && DRIVE_HW_PIN_ENC_B == 3, "the encoder must stay on INT0/INT1");
static_assert(DRIVE_HW_PIN_PWM == 9, "the PWM must stay on OC1A");
static_assert(DRIVE_HW_PIN_RUN < 8 && DRIVE_HW_PIN_INA < 8, "RUN and INA are on port D");
static_assert(DRIVE_HW_PIN_INB >= 8 && DRIVE_HW_PIN_LED >= 8 && DRIVE_HW_PIN_LED <= 13, "INB and LED are on port B");

static const uint8_t DRIVE_HW_TICK_COUNTS = 250;  // Timer2 counts per tick
static_assert(F_CPU == 16000000UL && DRIVE_HW_TICK_HZ == 1000, "Timer2 is set up for a 1 kHz tick at 16 MHz");

// Serial ring buffers: the ISR owns one index of each, the main loop the other (8-bit, so reads are atomic).
// The transmit ring holds a whole status reply (about 150 bytes): replies to the host's polls then never make the
// main loop wait for the line, which would delay the control ticks behind them (by 3.5 ms per status with 64 bytes).
// The receive ring holds rx_window bytes of requests (the spec's promise to a sender), so a whole request always fits.
static const uint8_t DRIVE_HW_UART_SIZE = 128;  // receive ring, a power of two
static const uint16_t DRIVE_HW_UART_TX_SIZE = 256;  // transmit ring: the uint8 indices wrap by themselves
static_assert(DRIVE_HW_UART_SIZE - 1 == PROTO_RX_WINDOW, "the receive ring holds the spec's rx_window");
static volatile uint8_t uart_rx_buf[DRIVE_HW_UART_SIZE];
static volatile uint8_t uart_tx_buf[DRIVE_HW_UART_TX_SIZE];
static volatile uint8_t uart_rx_head, uart_rx_tail, uart_tx_head, uart_tx_tail;
// What the receive ring lost, counted by its ISR; the main loop takes it with interrupts off (drive_hw_uart_loss).
static ProtoLineLoss uart_rx_loss;

// Written by the encoder ISRs, read with interrupts off (ATOMIC_BLOCK is a memory barrier).
static QuadDecoder encoder;
static volatile uint32_t tick_count;

// AB state of the motor encoder (bit 1 = A on PD2, bit 0 = B on PD3).
static inline uint8_t encoder_read_state(void) {
    uint8_t pins = PIND;
    return ((pins >> 1) & 0x02) | ((pins >> 3) & 0x01);
}

// Both encoder channels interrupt on every edge and share one handler; one table lookup per edge.
ISR(INT0_vect) { quad_decoder_step(&encoder, encoder_read_state()); }
ISR(INT1_vect, ISR_ALIASOF(INT0_vect));
ISR(TIMER2_COMPA_vect) { tick_count++; }

void drive_hw_init(void) {
    ATOMIC_BLOCK(ATOMIC_FORCEON) {
        // The gearmotor's Hall encoder drives its outputs (Pololu 37D boards), so no internal pull-ups.
        DDRD &= (uint8_t)~(DRIVE_HW_ENC_A_BIT | DRIVE_HW_ENC_B_BIT);
        PORTD &= (uint8_t)~(DRIVE_HW_ENC_A_BIT | DRIVE_HW_ENC_B_BIT | DRIVE_HW_RUN_BIT | DRIVE_HW_INA_BIT | DRIVE_HW_BUSY_BIT);
        PORTB &= (uint8_t)~(DRIVE_HW_INB_BIT | DRIVE_HW_PWM_BIT | DRIVE_HW_LED_BIT);
        DDRD |= DRIVE_HW_RUN_BIT | DRIVE_HW_INA_BIT | DRIVE_HW_BUSY_BIT;
        DDRB |= DRIVE_HW_INB_BIT | DRIVE_HW_PWM_BIT | DRIVE_HW_LED_BIT;
        // Timer1: fast PWM, mode 14 (TOP = ICR1), no prescaler, non-inverting on OC1A: 20 kHz.
        TCCR1A = _BV(COM1A1) | _BV(WGM11);
        TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS10);
        ICR1 = DRIVE_HW_PWM_TOP;
        OCR1A = 0;
        // Timer2: CTC, prescaler 64, OCR2A 249: 16 MHz / 64 / 250 = 1 kHz tick.
        TCCR2A = _BV(WGM21);
        TCCR2B = _BV(CS22);
        OCR2A = DRIVE_HW_TICK_COUNTS - 1;
        TCNT2 = 0;
        TIMSK2 = _BV(OCIE2A);
        // INT0 and INT1 on any logical change.
        quad_decoder_init(&encoder, encoder_read_state(), 0);
        EICRA = _BV(ISC00) | _BV(ISC10);
        EIFR = _BV(INTF0) | _BV(INTF1);
        EIMSK = _BV(INT0) | _BV(INT1);
        // ADC: AVCC reference, channel 0 (the current sense on A0), 16 MHz / 128 = 125 kHz; first conversion.
        ADMUX = _BV(REFS0);
        DIDR0 = _BV(ADC0D);
        ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
    }  // interrupts on from here (main() does not run the Arduino core's init())
}

void drive_hw_set_duty(int16_t duty_q14) {
    int16_t magnitude = duty_q14 < 0 ? (int16_t)-duty_q14 : duty_q14;
    // Full duty: compare above TOP, OC1A stays high.
    uint16_t compare = magnitude >= DRIVE_PID_DUTY_ONE
                           ? DRIVE_HW_PWM_TOP + 1
                           : (uint16_t)(((uint32_t)magnitude * (DRIVE_HW_PWM_TOP + 1) + DRIVE_PID_DUTY_ONE / 2) >> 14);
    if (duty_q14 > 0) PORTD |= DRIVE_HW_INA_BIT; else PORTD &= (uint8_t)~DRIVE_HW_INA_BIT;
    if (duty_q14 < 0) PORTB |= DRIVE_HW_INB_BIT; else PORTB &= (uint8_t)~DRIVE_HW_INB_BIT;
    OCR1A = compare;
}

int32_t drive_hw_encoder_counts(void) {
    int32_t value;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { value = encoder.position_counts; }
    return value;
}

void drive_hw_encoder_shift(int32_t offset_counts) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { encoder.position_counts -= offset_counts; }
}

uint16_t drive_hw_encoder_errors(void) {
    uint16_t value;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { value = encoder.error_count; }
    return value;
}

uint32_t drive_hw_ticks(void) {
    uint32_t value;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { value = tick_count; }
    return value;
}

void drive_hw_set_busy(bool busy) {
    if (busy) {
        PORTD |= DRIVE_HW_BUSY_BIT;
    } else {
        PORTD &= (uint8_t)~DRIVE_HW_BUSY_BIT;
    }
}

void drive_hw_set_run(bool running) {
    if (running) {
        PORTD |= DRIVE_HW_RUN_BIT;
        PORTB |= DRIVE_HW_LED_BIT;
    } else {
        PORTD &= (uint8_t)~DRIVE_HW_RUN_BIT;
        PORTB &= (uint8_t)~DRIVE_HW_LED_BIT;
    }
}

void drive_hw_eeprom_read(uint8_t* data, uint16_t len) {
    eeprom_read_block(data, (const void*)0, len);
}

void drive_hw_eeprom_write(const uint8_t* data, uint16_t len) {
    eeprom_update_block(data, (void*)0, len);  // only the bytes that differ are written
}

void drive_hw_uart_init(uint32_t baud) {
    uint16_t ubrr = (uint16_t)((F_CPU / 8UL + baud / 2) / baud - 1);  // U2X: 250000 baud -> 7, exact
    UCSR0A = _BV(U2X0);  // before UBRR0L: simavr 1.6 takes its byte time from U2X at the UBRR0L write
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);              // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

// A received byte: kept, or counted lost when the ring is full (and, until the main loop takes that loss, every byte
// after it), so that no line is ever merged with another.
ISR(USART_RX_vect) {
    uint8_t byte = UDR0;
    uint8_t head = uart_rx_head;
    uint8_t next = (uint8_t)((head + 1) & (DRIVE_HW_UART_SIZE - 1));
    if (proto_line_loss_arrive(&uart_rx_loss, byte, next != uart_rx_tail)) {
        uart_rx_buf[head] = byte;
        uart_rx_head = next;
    }
}

// The transmitter is ready for the next byte: send one, or stop asking when the buffer is empty.
ISR(USART_UDRE_vect) {
    uint8_t tail = uart_tx_tail;
    if (tail == uart_tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = uart_tx_buf[tail];
    uart_tx_tail = (uint8_t)((tail + 1) & (DRIVE_HW_UART_TX_SIZE - 1));
}

void drive_hw_uart_write(const uint8_t* data, size_t len) {
    while (len--) {
        uint8_t head = uart_tx_head;
        uint8_t next = (uint8_t)((head + 1) & (DRIVE_HW_UART_TX_SIZE - 1));
        while (next == uart_tx_tail) {
        }  // full: the UDRE interrupt makes room
        uart_tx_buf[head] = *data++;
        uart_tx_head = next;
        UCSR0B |= _BV(UDRIE0);
    }
}

uint8_t drive_hw_uart_available(void) {
    return (uint8_t)((uart_rx_head - uart_rx_tail) & (DRIVE_HW_UART_SIZE - 1));
}

uint8_t drive_hw_uart_read(void) {
    uint8_t tail = uart_rx_tail;
    uint8_t byte = uart_rx_buf[tail];
    uart_rx_tail = (uint8_t)((tail + 1) & (DRIVE_HW_UART_SIZE - 1));
    return byte;
}

ProtoLineLoss drive_hw_uart_loss(void) {
    ProtoLineLoss taken = {0, 0};
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if ((uart_rx_loss.flags & PROTO_LOSS_LOST) && uart_rx_head == uart_rx_tail) {
            proto_line_loss_take(&uart_rx_loss, &taken);
        }
    }
    return taken;
}

uint16_t drive_hw_current_raw(void) {
    static uint16_t last;
    if (!(ADCSRA & _BV(ADSC))) {
        last = ADC;
        ADCSRA |= _BV(ADSC);
    }
    return last;
}
