// Fake nRF52840 SAADC registers (the subset the Nano sketch touches): see README.md.
#pragma once
#include <stdint.h>

typedef struct {
    volatile uint32_t PSELP;
    volatile uint32_t PSELN;
    volatile uint32_t CONFIG;
    volatile uint32_t LIMIT;
} NRF_SAADC_CH_Type;

typedef struct {
    volatile uint32_t PTR;
    volatile uint32_t MAXCNT;
    volatile uint32_t AMOUNT;
} NRF_SAADC_RESULT_Type;

typedef struct {
    volatile uint32_t TASKS_START;
    volatile uint32_t TASKS_SAMPLE;
    volatile uint32_t TASKS_STOP;
    volatile uint32_t TASKS_CALIBRATEOFFSET;
    volatile uint32_t EVENTS_STARTED;
    volatile uint32_t EVENTS_END;
    volatile uint32_t EVENTS_DONE;
    volatile uint32_t EVENTS_RESULTDONE;
    volatile uint32_t EVENTS_CALIBRATEDONE;
    volatile uint32_t EVENTS_STOPPED;
    volatile uint32_t ENABLE;
    NRF_SAADC_CH_Type CH[8];
    volatile uint32_t RESOLUTION;
    volatile uint32_t OVERSAMPLE;
    volatile uint32_t SAMPLERATE;
    NRF_SAADC_RESULT_Type RESULT;
} NRF_SAADC_Type;

extern NRF_SAADC_Type *const NRF_SAADC;

#define SAADC_ENABLE_ENABLE_Pos 0
#define SAADC_ENABLE_ENABLE_Disabled 0
#define SAADC_ENABLE_ENABLE_Enabled 1
#define SAADC_RESOLUTION_VAL_12bit 2
#define SAADC_OVERSAMPLE_OVERSAMPLE_Bypass 0
#define SAADC_CH_CONFIG_RESP_Pos 0
#define SAADC_CH_CONFIG_RESP_Bypass 0
#define SAADC_CH_CONFIG_RESN_Pos 4
#define SAADC_CH_CONFIG_RESN_Bypass 0
#define SAADC_CH_CONFIG_GAIN_Pos 8
#define SAADC_CH_CONFIG_GAIN_Gain1_4 3
#define SAADC_CH_CONFIG_REFSEL_Pos 12
#define SAADC_CH_CONFIG_REFSEL_VDD1_4 1
#define SAADC_CH_CONFIG_TACQ_Pos 16
#define SAADC_CH_CONFIG_TACQ_10us 2
#define SAADC_CH_CONFIG_MODE_Pos 20
#define SAADC_CH_CONFIG_MODE_SE 0
#define SAADC_CH_PSELP_PSELP_AnalogInput2 3
#define SAADC_CH_PSELP_PSELP_AnalogInput3 4
#define SAADC_CH_PSELN_PSELN_NC 0
