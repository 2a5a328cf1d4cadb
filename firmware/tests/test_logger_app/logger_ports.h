// The ports logger_app.h asks for, as fakes over logger_fakes.h's FakePorts, and that instance: include in exactly one
// file of a program (the logger's host tests, the logger fuzz targets), after defining LOGGER_PORTS_CHECK(ok, what),
// how a broken expectation of a port is reported (doctest's CHECK_MESSAGE, FUZZ_CHECK).
#ifndef LOGGER_PORTS_H
#define LOGGER_PORTS_H

#ifndef LOGGER_PORTS_CHECK
#error "define LOGGER_PORTS_CHECK(ok, what) before including logger_ports.h"
#endif

#include "logger_fakes.h"

FakePorts fake;

void logger_port_write(const char* data, size_t len)
{
    if (fake.tx.empty()) {
        fake.out.append(data, len);
    } else {
        fake.tx.push_back({nullptr, 0, std::string(data, len)});
    }
}

void logger_port_bulk_write(const uint8_t* data, size_t len)
{
    fake.tx.push_back({data, len, std::string()});
    if (fake.uart_step == SIZE_MAX) {
        fake_uart_send(SIZE_MAX);
    }
}

size_t logger_port_bulk_left(void)
{
    fake.bulk_polls++;
    fake_uart_send(fake.uart_step);
    return fake_bulk_left();
}

bool logger_port_save(const uint8_t* image, size_t len)
{
    ProtoParamValues p;
    LOGGER_PORTS_CHECK(param_table_decode(&p, image, len) == PARAM_TABLE_OK, "a saved image loads back");
    fake.eeprom.assign(image, image + len);
    return fake.save_ok;
}

void logger_port_i2c_khz(uint16_t khz)
{
    fake.i2c_khz = khz;
}

void logger_port_sampling_start(const LoggerPlan* plan)
{
    LOGGER_PORTS_CHECK(plan->n_every <= plan->n_total && plan->n_total <= LOGGER_XFER_MAX, "the plan fits its table");
    fake.plan = *plan;
    fake.sampling = true;
    fake.starts++;
}

void logger_port_sampling_stop(void)
{
    fake.sampling = false;
    fake.stops++;
}

const LoggerSample* logger_port_sample_peek(void)
{
    return fake.samples.empty() ? nullptr : &fake.samples.front();
}

void logger_port_sample_pop(void)
{
    fake.samples.pop_front();
}

bool logger_port_edge_peek(LoggerEdge* edge)
{
    if (fake.edges.empty()) {
        return false;
    }
    *edge = fake.edges.front();
    return true;
}

void logger_port_edge_pop(void)
{
    fake.edges.pop_front();
}

uint8_t logger_port_run(void)
{
    return fake.run;
}

uint8_t logger_port_wheel_decoder(void)
{
    return fake.wheel_decoder;
}

uint8_t logger_port_wheel_errors(void)
{
    return fake.wheel_errors;
}

#endif
