/*
 * nano33ble_tactile - Eleven's tentacle sensors on an Arduino Nano 33 BLE (nRF52840).
 *
 * Samples the tip FSR (voltage divider on A0) and the CNT yarn (divider on A1) at 83 Hz from
 * a timer interrupt, frames the samples with tacplan_frames.h (seq, device microseconds, raw
 * FSR, raw bend, flags, CRC-8) and notifies them over BLE from loop(). Formats and UUIDs:
 * tacplan/hardware/firmware/README.md; the Pi side is tacplan/hardware/tactile_codec.py and
 * the UUIDs in tacplan/hardware/eleven.py (tests/hardware/test_firmware.py checks that this
 * file and the Python agree).
 *
 * GATT service TACTILE_SERVICE_UUID:
 *   notify       1 + 12 n bytes   (version << 4 | n) then n samples, oldest first
 *   calibration  20 bytes r/w     the constants the Pi's calibration uses (stored here, applied
 *                                 on the Pi); a write that the codec refuses is undone
 *   device info  4 bytes read     notification format, calibration format, firmware version
 *
 * Timing: an mbed::Ticker interrupt every 12048 us reads both channels with the SAADC
 * directly (two 10 us acquisitions, ~30 us in the ISR; mbed's analogRead takes a mutex and
 * must not run in an ISR) and pushes the sample into a single-producer ring; loop() runs
 * BLE.poll() and notifies. No heap allocation after setup (ArduinoBLE allocates its
 * attribute table once in BLE.begin()).
 *
 * Build: arduino-cli compile -b arduino:mbed_nano:nano33ble \
 *          --library tacplan/hardware/firmware tacplan/hardware/firmware/nano33ble_tactile
 */
#include <Arduino.h>
#include <ArduinoBLE.h>
#include <mbed.h>
#include <nrf.h>

#include <chrono>

#include <tacplan_control_logic.h>
#include <tacplan_frames.h>

// ---- configuration ------------------------------------------------------------------------
#define FIRMWARE_VERSION 0x0100 /* 1.0, major << 8 | minor */
#define SAMPLE_PERIOD_US 12048  /* 83 Hz */
#ifndef SAMPLES_PER_NOTIFY
#define SAMPLES_PER_NOTIFY 1 /* 1 fits MTU 23; up to 15 once the central negotiated >= 184 */
#endif
#define MAX_WAIT_US 30000 /* notify a partial batch once its oldest sample waited this long */
#define FSR_AIN SAADC_CH_PSELP_PSELP_AnalogInput2  /* A0 = P0.04 = AIN2 */
#define BEND_AIN SAADC_CH_PSELP_PSELP_AnalogInput3 /* A1 = P0.05 = AIN3 */

#define TACTILE_SERVICE_UUID "7ac7a100-0001-4c3e-9b1d-7ac7e1e7e000"
#define TACTILE_NOTIFY_UUID "7ac7a100-0002-4c3e-9b1d-7ac7e1e7e000"
#define CALIBRATION_UUID "7ac7a100-0003-4c3e-9b1d-7ac7e1e7e000"
#define DEVICE_INFO_UUID "7ac7a100-0004-4c3e-9b1d-7ac7e1e7e000"

// ---- state shared with the ISR ------------------------------------------------------------
static tp_ring_t ring;
static tp_sampler_t sampler;
static volatile int16_t saadc_result[2];
static mbed::Ticker ticker;

// ---- BLE ------------------------------------------------------------------------------------
static BLEService tactileService(TACTILE_SERVICE_UUID);
static BLECharacteristic notifyChar(TACTILE_NOTIFY_UUID, BLERead | BLENotify,
                                    1 + TP_TACTILE_SAMPLE_LEN * TP_TACTILE_MAX_SAMPLES, false);
static BLECharacteristic calChar(CALIBRATION_UUID, BLERead | BLEWrite, TP_CAL_LEN, true);
static BLECharacteristic infoChar(DEVICE_INFO_UUID, BLERead, TP_INFO_LEN, true);

static uint8_t cal_stored[TP_CAL_LEN]; /* the accepted calibration payload */
static uint32_t notifications_sent = 0;
static uint32_t cal_refused = 0;

// ---- calibration persistence (isolated: RAM by default) -----------------------------------
// With TACPLAN_CAL_FLASH=1 the payload is kept in an mbed TDBStore on internal flash
// [unverified on hardware: the region below must not overlap the sketch]. Without it the
// calibration lives in RAM and a reboot restores the defaults: `tacplan eleven calibrate
// CONFIG --write` pushes the wiring file's constants again.
#if defined(TACPLAN_CAL_FLASH) && TACPLAN_CAL_FLASH
#include <FlashIAPBlockDevice.h>
#include <TDBStore.h>
static FlashIAPBlockDevice cal_bd(0xF0000, 0x8000);
static mbed::TDBStore cal_kv(&cal_bd);
static bool cal_store_load(uint8_t *buf) {
    size_t got = 0;
    if (cal_kv.init() != 0) return false;
    return cal_kv.get("tacplan_cal", buf, TP_CAL_LEN, &got) == 0 && got == TP_CAL_LEN;
}
static void cal_store_save(const uint8_t *buf) { cal_kv.set("tacplan_cal", buf, TP_CAL_LEN, 0); }
#else
static bool cal_store_load(uint8_t *) { return false; }
static void cal_store_save(const uint8_t *) {}
#endif

// ---- sampling (ISR context) -----------------------------------------------------------------
static void saadc_init() {
    NRF_SAADC->ENABLE = SAADC_ENABLE_ENABLE_Disabled << SAADC_ENABLE_ENABLE_Pos;
    NRF_SAADC->RESOLUTION = SAADC_RESOLUTION_VAL_12bit;
    NRF_SAADC->OVERSAMPLE = SAADC_OVERSAMPLE_OVERSAMPLE_Bypass;
    const uint32_t config = (SAADC_CH_CONFIG_RESP_Bypass << SAADC_CH_CONFIG_RESP_Pos) |
                            (SAADC_CH_CONFIG_RESN_Bypass << SAADC_CH_CONFIG_RESN_Pos) |
                            (SAADC_CH_CONFIG_GAIN_Gain1_4 << SAADC_CH_CONFIG_GAIN_Pos) |
                            (SAADC_CH_CONFIG_REFSEL_VDD1_4 << SAADC_CH_CONFIG_REFSEL_Pos) |
                            (SAADC_CH_CONFIG_TACQ_10us << SAADC_CH_CONFIG_TACQ_Pos) |
                            (SAADC_CH_CONFIG_MODE_SE << SAADC_CH_CONFIG_MODE_Pos);
    // Gain 1/4 against VDD/4: full scale = VDD, so a divider fed from VDD reads ratiometric.
    NRF_SAADC->CH[0].CONFIG = config;
    NRF_SAADC->CH[0].PSELP = FSR_AIN;
    NRF_SAADC->CH[0].PSELN = SAADC_CH_PSELN_PSELN_NC;
    NRF_SAADC->CH[1].CONFIG = config;
    NRF_SAADC->CH[1].PSELP = BEND_AIN;
    NRF_SAADC->CH[1].PSELN = SAADC_CH_PSELN_PSELN_NC;
    NRF_SAADC->RESULT.PTR = (uint32_t)(uintptr_t)saadc_result;
    NRF_SAADC->RESULT.MAXCNT = 2;
    NRF_SAADC->ENABLE = SAADC_ENABLE_ENABLE_Enabled << SAADC_ENABLE_ENABLE_Pos;
    NRF_SAADC->EVENTS_CALIBRATEDONE = 0;
    NRF_SAADC->TASKS_CALIBRATEOFFSET = 1;
    while (!NRF_SAADC->EVENTS_CALIBRATEDONE) {
    }
}

static void sample_isr() {
    const uint32_t now_us = micros();
    NRF_SAADC->EVENTS_STARTED = 0;
    NRF_SAADC->TASKS_START = 1;
    while (!NRF_SAADC->EVENTS_STARTED) {
    }
    NRF_SAADC->EVENTS_END = 0;
    NRF_SAADC->TASKS_SAMPLE = 1; /* scan mode: both channels, then END */
    while (!NRF_SAADC->EVENTS_END) {
    }
    NRF_SAADC->EVENTS_STOPPED = 0;
    NRF_SAADC->TASKS_STOP = 1;
    while (!NRF_SAADC->EVENTS_STOPPED) {
    }
    tp_tactile_sample_t s;
    tp_sampler_take(&sampler, now_us, saadc_result[0], saadc_result[1], &s);
    tp_ring_push(&ring, &s); /* a full ring drops the sample: the host sees a seq gap */
}

// ---- BLE side (loop context) ----------------------------------------------------------------
static void notify_pending() {
    static uint8_t buf[1 + TP_TACTILE_SAMPLE_LEN * TP_TACTILE_MAX_SAMPLES];
    tp_tactile_sample_t batch[TP_TACTILE_MAX_SAMPLES];
    tp_tactile_sample_t oldest;
    for (;;) {
        const uint32_t waiting = tp_ring_count(&ring);
        if (!tp_ring_peek(&ring, 0, &oldest)) return;
        const uint32_t n = tp_batch_count(waiting, oldest.t_us, micros(), SAMPLES_PER_NOTIFY,
                                          MAX_WAIT_US);
        if (n == 0) return;
        for (uint32_t i = 0; i < n; i++) tp_ring_peek(&ring, i, &batch[i]);
        const int len = tp_tactile_pack_notification(batch, n, buf, sizeof buf);
        if (len > 0) {
            if (!notifyChar.writeValue(buf, len)) return; /* stack busy: retry next loop */
            notifications_sent++;
        }
        tp_ring_drop(&ring, n);
    }
}

static void on_calibration_written() {
    tp_calibration_t c;
    if (tp_cal_unpack(calChar.value(), (size_t)calChar.valueLength(), &c) == TP_OK) {
        memcpy(cal_stored, calChar.value(), TP_CAL_LEN);
        cal_store_save(cal_stored);
    } else {
        cal_refused++;
    }
    calChar.writeValue(cal_stored, TP_CAL_LEN); /* a refused write reads back the old one */
}

void setup() {
    Serial.begin(115200);
    pinMode(LED_BUILTIN, OUTPUT);
    tp_ring_init(&ring);
    tp_sampler_init(&sampler, SAMPLE_PERIOD_US);

    if (!cal_store_load(cal_stored)) {
        tp_calibration_t c;
        tp_cal_default(&c);
        tp_cal_pack(&c, cal_stored, sizeof cal_stored);
    }
    uint8_t info[TP_INFO_LEN];
    tp_info_pack(FIRMWARE_VERSION, info, sizeof info);

    if (!BLE.begin()) {
        Serial.println("BLE.begin failed");
        for (;;) {
            digitalWrite(LED_BUILTIN, !digitalRead(LED_BUILTIN));
            delay(100);
        }
    }
    BLE.setLocalName("tacplan-nano");
    BLE.setDeviceName("tacplan-nano");
    BLE.setConnectionInterval(6, 12); /* ask for 7.5-15 ms (the central decides) */
    BLE.setAdvertisedService(tactileService);
    tactileService.addCharacteristic(notifyChar);
    tactileService.addCharacteristic(calChar);
    tactileService.addCharacteristic(infoChar);
    BLE.addService(tactileService);
    calChar.writeValue(cal_stored, TP_CAL_LEN);
    infoChar.writeValue(info, TP_INFO_LEN);
    BLE.advertise();

    saadc_init();
    ticker.attach(&sample_isr, std::chrono::microseconds(SAMPLE_PERIOD_US));
}

void loop() {
    BLE.poll();
    BLEDevice central = BLE.central();
    if (calChar.written()) on_calibration_written();
    if (central && central.connected() && notifyChar.subscribed()) {
        notify_pending();
    } else {
        tp_ring_drop(&ring, tp_ring_count(&ring)); /* nobody listens: keep only fresh data */
    }
}
