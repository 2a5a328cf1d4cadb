// RedBoard tail drive: wires the hardware layer to the portable drive application (firmware/lib/drive_app).
#include <Arduino.h>
#include <avr/sleep.h>

#include "drive_app.h"
#include "drive_hw.h"

#ifndef DRIVE_BUILD_ID
#define DRIVE_BUILD_ID "dev"
#endif

static DriveApp app;

void drive_port_write(const char* data, size_t len) {
    drive_hw_uart_write((const uint8_t*)data, len);
}

bool drive_port_save(const uint8_t* image, size_t len) {
    drive_hw_eeprom_write(image, (uint16_t)len);
    uint8_t check[PARAM_TABLE_IMAGE_SIZE];
    drive_hw_eeprom_read(check, (uint16_t)len);
    return memcmp(check, image, len) == 0;
}

void setup() {
    drive_hw_init();
    drive_hw_uart_init(PROTO_BAUD);
    uint8_t image[PARAM_TABLE_IMAGE_SIZE];
    drive_hw_eeprom_read(image, sizeof(image));
    drive_app_init(&app, image, sizeof(image), 0, DRIVE_BUILD_ID);
}

void loop() {
    static uint32_t ticks_done;
    // Control ticks first: each is 1 ms of Timer2, stamped with its own time (ticks x 1000 us); the loop
    // catches up if a reply took long. Requests are stamped with the last tick's time: the control's clock.
    uint32_t ticks = drive_hw_ticks();
    bool ticked = ticks_done != ticks;
    while (ticks_done != ticks) {
        ticks_done++;
        drive_hw_set_busy(true);
        DriveOutput out = drive_app_tick(&app, ticks_done * DRIVE_APP_TICK_US, drive_hw_encoder_counts(),
                                         drive_hw_current_raw());
        drive_hw_set_duty(out.duty_q14);
        drive_hw_set_run(out.run_line);
        drive_hw_set_busy(false);
    }
    if (ticked) {
        drive_app_poll(&app);
    }
    while (drive_hw_uart_available() > 0) {
        drive_app_byte(&app, drive_hw_uart_read(), ticks_done * DRIVE_APP_TICK_US);  // the last tick's time
    }
    ProtoLineLoss loss = drive_hw_uart_loss();
    if (loss.flags) {
        drive_app_gap(&app, &loss);  // after every byte that came before the loss
    }
    // Idle until the next interrupt (tick, serial byte, encoder edge) when nothing is pending. The
    // instruction after sei always runs before an interrupt, so no wake-up is lost in between.
    cli();
    if (drive_hw_ticks() == ticks_done && drive_hw_uart_available() == 0) {
        set_sleep_mode(SLEEP_MODE_IDLE);
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}

// Replaces the Arduino core's main(): its init() sets up Timer0 for millis()/micros() and the ADC,
// neither used here (Timer2's tick is the clock). drive_hw_init enables the interrupts.
int main(void) {
    setup();
    for (;;) {
        loop();
    }
}
