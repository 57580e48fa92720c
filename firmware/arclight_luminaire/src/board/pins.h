// GENERATED from hardware/pins.json by host/arclight/board/pins.py -- do not edit by hand.
// Regenerate: make -C firmware pins      Check: make -C firmware pins-check (part of every build)
#pragma once

#define BOARD_PIN_MAP_SCHEMA "arclight-pins/1"
#define BOARD_CHANNEL_COUNT 5
#define BOARD_CHANNEL_PORT_LETTER 'B'
#define BOARD_CH0_BIT 0  // D8 = PB0: DD312 EN, luminaire body / rim ring
#define BOARD_CH1_BIT 1  // D9 = PB1: DD312 EN, radial strip N
#define BOARD_CH2_BIT 2  // D10 = PB2: DD312 EN, radial strip E
#define BOARD_CH3_BIT 3  // D11 = PB3: DD312 EN, radial strip S
#define BOARD_CH4_BIT 4  // D12 = PB4: DD312 EN, radial strip W
#define BOARD_CHANNEL_MASK 0x1F
#define BOARD_STATUS_LED_BIT 5  // D13 = PB5
#define BOARD_WS2812_BIT 7  // D7 = PD7
#define BOARD_WS2812_PORT_LETTER 'D'
#define BOARD_UART_BAUD 115200UL
#define BOARD_EN_ACTIVE_HIGH 1  // ASSUMPTION, see hardware/pins.json
