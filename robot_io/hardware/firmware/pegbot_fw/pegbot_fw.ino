// pegbot firmware for the Arduino Uno: the host's line protocol (robot_io/hardware/PROTOCOL.md) over
// USB serial at BAUD (1,000,000 by default: exact at 16 MHz, U2X, UBRR 1; `make BAUD=115200`
// for a USB bridge that cannot), four MG996R servos through a PCA9685 (I2C, 50 Hz) and the two
// track motors through an L298N. It never blocks: bytes are parsed as they arrive, and a
// watchdog stops the motors (and holds the servos where they are) when no valid command
// has arrived for WATCHDOG_MS (robot.toml's motors.watchdog_s). It starts with every servo
// output off (no pulse: the servo holds nothing and goes nowhere); a servo's first S count is written as it comes (the host's
// park pose, where the arm was left), and from then on each S line moves a servo by at most
// SLEW_COUNTS: more than the plan's speed limit allows in one 20 ms frame, so verified plans
// pass unchanged while a blind jump is spread over frames. The AVR's own watchdog (250 ms)
// restarts a sketch that hangs (a locked I2C bus, say): the pins fall back to inputs, which
// stops the motors, and the board comes back as after any reset (servo outputs off, S and M
// refused until HELLO).
#include <Arduino.h>
#include <Wire.h>
#include <avr/wdt.h>

#define FW_NAME "pegbot-fw"
#define PROTOCOL_VERSION 3
#ifndef BAUD
#define BAUD 1000000UL
#endif
#define MAX_LINE 64
#ifndef WATCHDOG_MS
#define WATCHDOG_MS 300UL  // robot.toml motors.watchdog_s
#endif

#define PCA_ADDR 0x40
#define PCA_MODE1 0x00
#define PCA_PRESCALE 0xFE
#define PCA_LED0_ON_L 0x06
// The PCA9685's figures come from robot.toml at build time (the Makefile's defaults are the
// packaged robot.toml's; `pegbot emulate` passes the ones of the --params in use).
#ifndef PCA_PRESCALE_VALUE
#define PCA_PRESCALE_VALUE 121  // round(25 MHz / (4096 * 50 Hz)) - 1
#endif
#define N_SERVOS 4
// the whole counts inside 500-2500 us at 50 Hz (4.88 us each): the servos' safe range
#ifndef COUNT_MIN
#define COUNT_MIN 103
#endif
#ifndef COUNT_MAX
#define COUNT_MAX 512
#endif
#ifndef SLEW_COUNTS
#define SLEW_COUNTS 17  // per S line: the plan's 5.98 rad/s over 20 ms is 15.6 counts
#endif
#define PCA_FULL_OFF 0x1000  // LEDn_OFF bit 12: the output held low

// L298N: ENA/ENB are PWM pins (timer 0), IN1..IN4 set each motor's direction
#define PIN_ENA 5
#define PIN_ENB 6
#define PIN_IN1 7
#define PIN_IN2 8
#define PIN_IN3 12
#define PIN_IN4 13

enum ErrorCode { E_NONE = 0, E_CHECKSUM, E_SYNTAX, E_RANGE, E_LONG, E_UNKNOWN, E_RESET };
static const char *const ERROR_NAMES[] = {"NONE", "CHECKSUM", "SYNTAX", "RANGE", "LONG", "UNKNOWN", "RESET"};
// false from boot until a HELLO: S and M are refused (ERR RESET) so that a host whose board
// restarted under it (a brown-out, a reset) learns so instead of sending a blind jump
static bool greeted = false;

static char line[MAX_LINE + 1];
static uint8_t line_len = 0;
static bool overlong = false;
static bool bad_char = false;
static unsigned long last_valid_ms = 0;
static bool watchdog_tripped = false;
static uint8_t last_error = E_NONE;
static uint16_t bad_lines = 0;
static uint16_t good_lines = 0;
static uint16_t servo_counts[N_SERVOS] = {PCA_FULL_OFF, PCA_FULL_OFF, PCA_FULL_OFF, PCA_FULL_OFF};
static bool servo_on[N_SERVOS] = {false, false, false, false};

static void pca_write(uint8_t reg, uint8_t value) {
  Wire.beginTransmission(PCA_ADDR);
  Wire.write(reg);
  Wire.write(value);
  Wire.endTransmission();
}

// All four channels in one transaction (register auto-increment, 17 bytes: within Wire's
// 32-byte buffer): the PCA9685 changes its outputs at the STOP (MODE2.OCH = 0), so the
// servos get a frame's counts together. Written a channel at a time, a PWM period could
// start between two of them and carry a mix that no plan verified (a shoulder's step
// without the elbow's: 1.6 mm of tip for 20 ms).
static void pca_set_all_counts(const uint16_t *off) {
  Wire.beginTransmission(PCA_ADDR);
  Wire.write(PCA_LED0_ON_L);
  for (uint8_t i = 0; i < N_SERVOS; i++) {
    Wire.write(0);
    Wire.write(0);
    Wire.write(off[i] & 0xFF);
    Wire.write(off[i] >> 8);
  }
  Wire.endTransmission();
}

static void pca_init() {
  pca_write(PCA_MODE1, 0x10);  // sleep, to set the prescaler
  pca_write(PCA_PRESCALE, PCA_PRESCALE_VALUE);
  pca_write(PCA_MODE1, 0x20);  // wake, register auto-increment
  delayMicroseconds(500);
  pca_write(PCA_MODE1, 0xA0);  // restart
}

static void set_motor(uint8_t en, uint8_t in_a, uint8_t in_b, int speed) {
  digitalWrite(in_a, speed > 0 ? HIGH : LOW);
  digitalWrite(in_b, speed < 0 ? HIGH : LOW);
  analogWrite(en, speed < 0 ? -speed : speed);
}

static void stop_motors() {
  set_motor(PIN_ENA, PIN_IN1, PIN_IN2, 0);
  set_motor(PIN_ENB, PIN_IN3, PIN_IN4, 0);
}

static uint8_t hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return 0xFF;
}

static uint8_t xor_str(const char *s, uint8_t x) {
  while (*s) x ^= (uint8_t)*s++;
  return x;
}

// reply "<KIND> <seq>[ <payload>]*XX\n" with XX the XOR of everything before '*'
static void reply(const char *kind, long seq, const char *payload) {
  char seqbuf[8];
  if (seq < 0) { seqbuf[0] = '?'; seqbuf[1] = 0; } else { ltoa(seq, seqbuf, 10); }
  uint8_t x = xor_str(kind, 0);
  x ^= ' ';
  x = xor_str(seqbuf, x);
  Serial.print(kind);
  Serial.print(' ');
  Serial.print(seqbuf);
  if (payload && *payload) {
    x ^= ' ';
    x = xor_str(payload, x);
    Serial.print(' ');
    Serial.print(payload);
  }
  Serial.print('*');
  if (x < 16) Serial.print('0');
  Serial.print(x, HEX);
  Serial.print('\n');
}

static void error(long seq, uint8_t code) {
  last_error = code;
  if (bad_lines < 65535) bad_lines++;
  reply("ERR", seq, ERROR_NAMES[code]);
}

// parse a decimal integer (optional sign) at *p; advance past it; false if none
static bool parse_int(char **p, long *out) {
  char *s = *p;
  while (*s == ' ') s++;
  bool neg = false;
  if (*s == '-' || *s == '+') { neg = (*s == '-'); s++; }
  if (*s < '0' || *s > '9') return false;
  long v = 0;
  uint8_t digits = 0;
  while (*s >= '0' && *s <= '9') {
    if (++digits > 6) return false;
    v = v * 10 + (*s - '0');
    s++;
  }
  if (*s != ' ' && *s != 0) return false;
  *out = neg ? -v : v;
  *p = s;
  return true;
}

static bool at_end(char *p) {
  while (*p == ' ') p++;
  return *p == 0;
}

static void handle_line() {
  // "<seq> <CMD> [args]*XX"
  char *star = strrchr(line, '*');
  long seq = -1;
  char *p = line;
  long s;
  if (parse_int(&p, &s) && s >= 0 && s <= 65535) seq = s;
  if (!star || star[1] == 0 || star[2] == 0 || star[3] != 0) { error(seq, E_SYNTAX); return; }
  uint8_t hi = hexval(star[1]), lo = hexval(star[2]);
  if (hi == 0xFF || lo == 0xFF) { error(seq, E_SYNTAX); return; }
  uint8_t want = (hi << 4) | lo;
  *star = 0;
  if (xor_str(line, 0) != want) { error(seq, E_CHECKSUM); return; }
  if (seq < 0) { error(seq, E_SYNTAX); return; }
  while (*p == ' ') p++;
  char *cmd = p;
  while (*p && *p != ' ') p++;
  char saved = *p;
  *p = 0;
  char *args = p + (saved ? 1 : 0);
  char payload[40];
  bool write_servos = false;
  if (strcmp(cmd, "HELLO") == 0) {
    if (!at_end(args)) { error(seq, E_SYNTAX); return; }
    snprintf(payload, sizeof payload, "%s %d", FW_NAME, PROTOCOL_VERSION);
    greeted = true;
  } else if (!greeted && (strcmp(cmd, "S") == 0 || strcmp(cmd, "M") == 0)) {
    error(seq, E_RESET);
    return;
  } else if (strcmp(cmd, "S") == 0) {
    // the host's servo codec chose the counts; the slew limit only caps a jump
    long counts[N_SERVOS];
    for (uint8_t i = 0; i < N_SERVOS; i++) {
      if (!parse_int(&args, &counts[i])) { error(seq, E_SYNTAX); return; }
    }
    if (!at_end(args)) { error(seq, E_SYNTAX); return; }
    for (uint8_t i = 0; i < N_SERVOS; i++) {
      if (counts[i] < COUNT_MIN || counts[i] > COUNT_MAX) { error(seq, E_RANGE); return; }
    }
    for (uint8_t i = 0; i < N_SERVOS; i++) {
      long c = counts[i];
      if (servo_on[i]) {  // at most SLEW_COUNTS from the last count written
        long last = (long)servo_counts[i];
        if (c > last + SLEW_COUNTS) c = last + SLEW_COUNTS;
        if (c < last - SLEW_COUNTS) c = last - SLEW_COUNTS;
      }
      servo_counts[i] = (uint16_t)c;
      servo_on[i] = true;
    }
    write_servos = true;  // after the ACK: the reply's bytes leave while the I2C writes run
    payload[0] = 0;
  } else if (strcmp(cmd, "M") == 0) {
    long left, right;
    if (!parse_int(&args, &left) || !parse_int(&args, &right) || !at_end(args)) { error(seq, E_SYNTAX); return; }
    if (left < -255 || left > 255 || right < -255 || right > 255) { error(seq, E_RANGE); return; }
    set_motor(PIN_ENA, PIN_IN1, PIN_IN2, (int)left);
    set_motor(PIN_ENB, PIN_IN3, PIN_IN4, (int)right);
    payload[0] = 0;
  } else if (strcmp(cmd, "Q") == 0) {
    if (!at_end(args)) { error(seq, E_SYNTAX); return; }
    snprintf(payload, sizeof payload, "wd=%d err=%s bad=%u ok=%u", watchdog_tripped ? 1 : 0,
             ERROR_NAMES[last_error], bad_lines, good_lines);
  } else {
    error(seq, E_UNKNOWN);
    return;
  }
  last_valid_ms = millis();
  watchdog_tripped = false;
  if (good_lines < 65535) good_lines++;
  reply("ACK", seq, payload);
  if (write_servos) {
    pca_set_all_counts(servo_counts);
  }
}

void setup() {
  MCUSR = 0;
  wdt_disable();  // a watchdog reset leaves the watchdog on, at its shortest period
  pinMode(PIN_IN1, OUTPUT);
  pinMode(PIN_IN2, OUTPUT);
  pinMode(PIN_IN3, OUTPUT);
  pinMode(PIN_IN4, OUTPUT);
  stop_motors();
  Serial.begin(BAUD);
  Wire.begin();
  Wire.setClock(400000);  // PCA9685 Fast-mode: a four-servo update in about 0.6 ms
  pca_init();
  pca_set_all_counts(servo_counts);
  last_valid_ms = millis();
  wdt_enable(WDTO_250MS);
}

void loop() {
  wdt_reset();
  while (Serial.available() > 0) {
    char c = (char)Serial.read();
    if (c == '\r') continue;
    if (c == '\n') {
      if (overlong) {
        error(-1, E_LONG);
      } else if (bad_char) {
        error(-1, E_SYNTAX);
      } else if (line_len > 0) {
        line[line_len] = 0;
        handle_line();
      }
      line_len = 0;
      overlong = false;
      bad_char = false;
    } else if (line_len < MAX_LINE && !overlong) {
      if ((uint8_t)c < 0x20 || (uint8_t)c > 0x7E) bad_char = true;  // only printable ASCII
      line[line_len++] = c;
    } else {
      overlong = true;
    }
  }
  if (!watchdog_tripped && millis() - last_valid_ms > WATCHDOG_MS) {
    stop_motors();  // the servos keep their last pulse: they hold where they are
    watchdog_tripped = true;
  }
}
