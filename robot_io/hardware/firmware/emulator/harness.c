/*
 * pegbot firmware emulator: runs the Uno firmware (ELF) under libsimavr and exposes its
 * UART as a pseudo-terminal, so that the host's pyserial code opens it exactly like
 * /dev/ttyACM0. It models a PCA9685 on the I2C bus (address 0x40) and logs every register
 * write, and watches the L298N's PWM (timer 0) and direction pins.
 *
 *   harness FIRMWARE.elf [--log FILE] [--free-running | --lockstep] [--boot-delay-ms MS]
 *
 * stdout carries exactly one line, "PTY <path>", once the device is ready; everything
 * else (libsimavr's messages) goes to stderr. The event log has one line per event:
 *   <t_us> BOOT                        power-on
 *   <t_us> RESET                       the host opened the port (DTR): the board resets
 *   <t_us> RESET watchdog|brown-out    the AVR's watchdog reset it, or a FAULT reset did
 *   <t_us> HANG                        a FAULT hang stopped the sketch
 *   <t_us> PCA <reg> <value>           a register write (hex)
 *   <t_us> SERVO <channel> <counts>    a channel's OFF count, at the STOP of the transaction
 *                                      that wrote its 4 bytes: the PCA9685's outputs change
 *                                      on STOP (MODE2.OCH = 0), all the transaction's at once
 *                                      (4096: full off, the output held low)
 *   <t_us> MOTOR <dutyA> <in1> <in2> <dutyB> <in3> <in4>   on every change
 * t_us is emulated time (microseconds). By default the emulation is paced to real time.
 *
 * --lockstep: no pty and no pacing; the caller owns the clock and drives the board over
 * stdin/stdout, one line each way (firmware in the loop, `robot_io.firmware_loop.loop`):
 *   OPEN <baud>            the host opened the port at that rate: a reset (DTR), then the
 *                          bootloader's wait, in emulated time
 *   BAUD <baud>            the host's rate changed
 *   RUN <t_us> <hex|->     these bytes reach the UART now (at the wire's rate); run the board
 *                          until emulated time t_us
 *   FAULT reset            a brown-out: the board restarts (no bootloader wait: optiboot
 *                          starts the sketch at once after any reset but an external one)
 *   FAULT hang             the sketch hangs (interrupts off, a jump to itself, as a bus
 *                          lock-up leaves it); the AVR's hardware watchdog, if set, resets it
 *   QUIT
 * and every command but QUIT is answered by one line:
 *   DONE <t_us> <c0> <c1> <c2> <c3> <dutyA> <in1> <in2> <dutyB> <in3> <in4> <resets> <hex|->
 * the PCA9685 channels' latched OFF counts (4096: off), the L298N's pins, the resets so far
 * (DTR, brown-out or watchdog) and the bytes the firmware sent meanwhile.
 *
 * The UART's rate is the firmware's (UBRR0, U2X0); the host's is the pty's (what pyserial
 * set). When they differ by more than 3%, as on a real wire, every byte arrives garbled
 * (high bit set, never a newline) in both directions.
 *
 * Opening the port resets the board, as the Uno's DTR line does: the sketch starts again
 * after the bootloader's wait (--boot-delay-ms, default 1000: a stock Uno's optiboot), and
 * bytes sent meanwhile are lost to the bootloader. Emulated time runs on across the reset.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_twi.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>
#include <simavr/sim_time.h>

#define PCA_ADDR8 0x80 /* 0x40 << 1 */
#define IO_TCCR0A 0x44
#define IO_OCR0A 0x47
#define IO_OCR0B 0x48
#define IO_PORTB 0x25
#define IO_PORTD 0x2B
#define IO_UCSR0A 0xC0
#define IO_UBRR0L 0xC4
#define IO_UBRR0H 0xC5
#define U2X0_BIT 0x02
#define SAMPLE_US 100
#define INBUF 8192

static volatile sig_atomic_t running = 1;
static avr_t *avr;
static FILE *event_log;
static int pty_master = -1;
static avr_irq_t *uart_in;
static int uart_xon = 1;
static unsigned char inbuf[INBUF];
static size_t in_head, in_tail;

static uint8_t pca_regs[256];
static int pca_selected, pca_index, pca_reg;
static avr_irq_t *twi_irq;
static int motor_last[6] = {-1, -1, -1, -1, -1, -1};

static unsigned long long t_base_us; /* emulated time before the last reset */
static int lockstep;
static unsigned char outbuf[INBUF];
static size_t out_len;
static int servo_latched[4] = {4096, 4096, 4096, 4096};
static int servo_pending[4];
static int servo_pending_mask; /* the channels this transaction wrote, latched at its STOP */
static long lockstep_baud;
static unsigned long long hold_until_us; /* the bootloader holds the sketch until then */
static unsigned resets;
static unsigned long long now_us(void) { return t_base_us + avr->cycle / (avr->frequency / 1000000); }

/* ---------------------------------------------------------------- the two ends' rates */
static int rates_match = 1;

static long host_baud(void) {
  if (lockstep) return lockstep_baud;
  struct termios t;
  if (tcgetattr(pty_master, &t) != 0) return 0;
  static const struct { speed_t code; long baud; } table[] = {
      {B9600, 9600}, {B19200, 19200}, {B38400, 38400}, {B57600, 57600}, {B115200, 115200},
      {B230400, 230400}, {B460800, 460800}, {B500000, 500000}, {B576000, 576000},
      {B921600, 921600}, {B1000000, 1000000}, {B1152000, 1152000}, {B1500000, 1500000},
      {B2000000, 2000000}};
  speed_t s = cfgetospeed(&t);
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
    if (table[i].code == s) return table[i].baud;
  return 0;
}

static long firmware_baud(void) {
  unsigned ubrr = avr->data[IO_UBRR0L] | ((avr->data[IO_UBRR0H] & 0x0F) << 8);
  unsigned div = (avr->data[IO_UCSR0A] & U2X0_BIT) ? 8 : 16;
  return (long)(avr->frequency / (div * (ubrr + 1)));
}

static void check_rates(void) {
  long h = host_baud(), f = firmware_baud();
  rates_match = h > 0 && labs(h - f) * 100 <= 3 * h;
}

static unsigned char on_the_wire(unsigned char c) { return rates_match ? c : (unsigned char)(0x80 | (c >> 1)); }

static void logf_event(const char *fmt, ...) {
  if (!event_log) return;
  va_list ap;
  fprintf(event_log, "%llu ", now_us());
  va_start(ap, fmt);
  vfprintf(event_log, fmt, ap);
  va_end(ap);
  fputc('\n', event_log);
  fflush(event_log);
}

static void quiet_logger(avr_t *a, const int level, const char *fmt, va_list args) {
  (void)a;
  if (level <= LOG_WARNING) vfprintf(stderr, fmt, args);
}

static void on_signal(int sig) { (void)sig; running = 0; }

/* ---------------------------------------------------------------- UART <-> pty */
static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  check_rates();
  unsigned char c = on_the_wire((unsigned char)value);
  if (lockstep) {
    if (out_len < INBUF) outbuf[out_len++] = c;
    return;
  }
  if (pty_master >= 0 && write(pty_master, &c, 1) < 0 && errno != EAGAIN) { /* host gone: drop */ }
}
static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; uart_xon = 1; }
static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; uart_xon = 0; }

static int host_opened(void);
static void reset_for_host(void);

/* the host's bytes, after any open that came before them: the kernel queues IN_OPEN at the
   open() itself, so a HELLO written at once after opening is never read ahead of its reset */
static void pump_input(void) {
  if (host_opened()) reset_for_host();
  if (in_head == in_tail) in_head = in_tail = 0;
  if (INBUF - in_tail > 256) {
    ssize_t n = read(pty_master, inbuf + in_tail, INBUF - in_tail);
    if (n > 0) in_tail += (size_t)n;
  }
  if (in_head < in_tail) check_rates();
  while (uart_xon && in_head < in_tail) avr_raise_irq(uart_in, on_the_wire(inbuf[in_head++]));
}

/* ---------------------------------------------------------------- PCA9685 on TWI */
static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  avr_twi_msg_irq_t v;
  v.u.v = value;
  if (v.u.twi.msg & TWI_COND_STOP) {
    pca_selected = 0;
    for (int ch = 0; ch < 4; ch++) {
      if (!(servo_pending_mask & (1 << ch))) continue;
      servo_latched[ch] = servo_pending[ch];
      logf_event("SERVO %d %d", ch, servo_pending[ch]);
    }
    servo_pending_mask = 0;
  }
  if (v.u.twi.msg & TWI_COND_START) {
    pca_selected = 0;
    pca_index = 0;
    if ((v.u.twi.addr & 0xFE) == PCA_ADDR8) {
      pca_selected = v.u.twi.addr;
      avr_raise_irq(twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, pca_selected, 1));
    }
  }
  if (!pca_selected) return;
  if (v.u.twi.msg & TWI_COND_WRITE) {
    avr_raise_irq(twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, pca_selected, 1));
    if (pca_index == 0) {
      pca_reg = v.u.twi.data;
    } else {
      pca_regs[pca_reg & 0xFF] = v.u.twi.data;
      logf_event("PCA %02X %02X", pca_reg & 0xFF, v.u.twi.data);
      if (pca_reg >= 0x06 && pca_reg < 0x06 + 4 * 16 && (pca_reg - 0x06) % 4 == 3) {
        int ch = (pca_reg - 0x06) / 4;
        /* bit 12 (LEDn_OFF_H bit 4) is "full off": logged as 4096, no pulse at all */
        int counts = pca_regs[pca_reg - 1] | ((pca_regs[pca_reg] & 0x1F) << 8);
        if (ch < 4) {
          servo_pending[ch] = counts & 0x1000 ? 4096 : counts;
          servo_pending_mask |= 1 << ch;
        }
      }
      if (pca_regs[0x00] & 0x20) pca_reg++; /* MODE1.AI: auto-increment */
    }
    pca_index++;
  }
  if (v.u.twi.msg & TWI_COND_READ) {
    avr_raise_irq(twi_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, pca_selected, pca_regs[pca_reg & 0xFF]));
    if (pca_regs[0x00] & 0x20) pca_reg++;
  }
}

/* ---------------------------------------------------------------- L298N pins */
static void motor_pins(const avr_t *a, int out[6]) {
  uint8_t tccr0a = a->data[IO_TCCR0A], portd = a->data[IO_PORTD], portb = a->data[IO_PORTB];
  out[0] = (tccr0a & 0x20) ? a->data[IO_OCR0B] : ((portd & 0x20) ? 255 : 0); /* D5 = OC0B */
  out[1] = (portd >> 7) & 1;
  out[2] = portb & 1;
  out[3] = (tccr0a & 0x80) ? a->data[IO_OCR0A] : ((portd & 0x40) ? 255 : 0); /* D6 = OC0A */
  out[4] = (portb >> 4) & 1;
  out[5] = (portb >> 5) & 1;
}

static avr_cycle_count_t sample_motors(avr_t *a, avr_cycle_count_t when, void *param) {
  (void)param;
  int now[6];
  motor_pins(a, now);
  if (memcmp(now, motor_last, sizeof now) != 0) {
    memcpy(motor_last, now, sizeof now);
    logf_event("MOTOR %d %d %d %d %d %d", now[0], now[1], now[2], now[3], now[4], now[5]);
  }
  return when + avr_usec_to_cycles(a, SAMPLE_US);
}

/* ---------------------------------------------------------------- DTR: reset on open */
static int host_open;
static long boot_delay_ms = 1000;
static int realtime = 1;

static void rearm(void) { /* after any reset: simavr drops the harness's timers */
  memset(motor_last, 0xFF, sizeof motor_last);
  avr_cycle_timer_register_usec(avr, SAMPLE_US, sample_motors, NULL);
}

/* the board has just been reset at emulated time t_us: time runs on from there (simavr may
   have restarted its cycle count), the reset is counted and logged, the timers re-armed */
static void restarted(unsigned long long t_us, const char *why) {
  t_base_us = t_us - avr->cycle / (avr->frequency / 1000000);
  resets++;
  rearm();
  if (why) logf_event("RESET %s", why);
  else logf_event("RESET");
}

static void reset_for_host(void) {
  unsigned long long t = now_us();
  avr_reset(avr);
  if (lockstep) { /* the bootloader's wait passes on the caller's clock */
    restarted(t, NULL);
    hold_until_us = t + (unsigned long long)boot_delay_ms * 1000ULL;
    in_head = in_tail = 0;
    uart_xon = 1;
    return;
  }
  restarted(t, NULL);
  t_base_us += (unsigned long long)boot_delay_ms * 1000ULL; /* emulated time jumps the wait */
  if (realtime) { /* the bootloader's wait, on the wall clock too; what arrives meanwhile is lost */
    struct timespec until, now;
    clock_gettime(CLOCK_MONOTONIC, &until);
    until.tv_sec += boot_delay_ms / 1000;
    until.tv_nsec += (boot_delay_ms % 1000) * 1000000L;
    if (until.tv_nsec >= 1000000000L) { until.tv_sec++; until.tv_nsec -= 1000000000L; }
    unsigned char junk[256];
    do {
      while (read(pty_master, junk, sizeof junk) > 0) {}
      usleep(1000);
      clock_gettime(CLOCK_MONOTONIC, &now);
    } while (running && (now.tv_sec < until.tv_sec || (now.tv_sec == until.tv_sec && now.tv_nsec < until.tv_nsec)));
  } /* emulated time jumped by the same delay: the pacing needs no adjustment */
  in_head = in_tail = 0;
  uart_xon = 1;
}

/* Every open of the pty's slave is a reset, as DTR makes it on a real Uno: counted by
   inotify (a host that closes and opens the port again between two looks at POLLHUP would
   be missed otherwise); POLLHUP's open-to-closed state is the fallback without inotify. */
static int open_watch = -1;

static int host_opened(void) { /* an IN_OPEN since the last look (inotify only) */
  int opened = 0;
  if (open_watch < 0) return 0;
  char buf[4096] __attribute__((aligned(__alignof__(struct inotify_event))));
  ssize_t n;
  while ((n = read(open_watch, buf, sizeof buf)) > 0) {
    for (char *p = buf; p < buf + n; p += sizeof(struct inotify_event) + ((struct inotify_event *)p)->len)
      if (((struct inotify_event *)p)->mask & IN_OPEN) opened = 1;
  }
  return opened;
}

static void watch_host(void) { /* without inotify (pump_input reads it before any byte) */
  struct pollfd pfd = {pty_master, POLLIN, 0};
  poll(&pfd, 1, 0);
  int open_now = !(pfd.revents & POLLHUP);
  if (open_watch < 0 && open_now && !host_open) reset_for_host();
  host_open = open_now;
}

/* ---------------------------------------------------------------- lockstep */
static char *hex_out(void) {
  static char text[2 * INBUF + 2];
  if (out_len == 0) return strcpy(text, "-");
  for (size_t i = 0; i < out_len; i++) sprintf(text + 2 * i, "%02X", outbuf[i]);
  out_len = 0;
  return text;
}

static void hex_in(const char *h) {
  if (!h || h[0] == '-') return;
  if (in_head == in_tail) in_head = in_tail = 0;
  for (; h[0] && h[1] && in_tail < INBUF; h += 2) {
    unsigned v;
    if (sscanf(h, "%2x", &v) != 1) break;
    inbuf[in_tail++] = (unsigned char)v;
  }
  if (in_head < in_tail) check_rates();
}

static int run_until(unsigned long long target_us) {
  const avr_cycle_count_t per_us = avr->frequency / 1000000;
  while (now_us() < target_us) {
    if (now_us() < hold_until_us) { /* in the bootloader: what arrives is lost */
      unsigned long long until = hold_until_us < target_us ? hold_until_us : target_us;
      t_base_us += until - now_us();
      in_head = in_tail = 0;
      continue;
    }
    avr_cycle_count_t end = (avr_cycle_count_t)(target_us - t_base_us) * per_us;
    while (avr->cycle < end) {
      while (uart_xon && in_head < in_tail) avr_raise_irq(uart_in, on_the_wire(inbuf[in_head++]));
      avr_cycle_count_t before = avr->cycle;
      int state = avr_run(avr);
      if (state == cpu_Done || state == cpu_Crashed) {
        fprintf(stderr, "firmware stopped (state %d) at %llu us\n", state, now_us());
        return -1;
      }
      if (avr->cycle < before || !avr_cycle_timer_status(avr, sample_motors, NULL)) {
        restarted(t_base_us + before / per_us, "watchdog"); /* the AVR's own watchdog */
        break;
      }
    }
  }
  return 0;
}

static void hang(void) {
  avr_flashaddr_t at = avr->flashend - 1; /* the flash's last word: rjmp . (0xCFFF) */
  avr->flash[at] = 0xFF;
  avr->flash[at + 1] = 0xCF;
  avr->sreg[S_I] = 0;
  avr->data[R_SREG] &= (uint8_t)~(1 << S_I);
  avr->pc = at;
  logf_event("HANG");
}

static int lockstep_main(void) {
  char *cmd = NULL;
  size_t cap = 0;
  ssize_t n;
  while ((n = getline(&cmd, &cap, stdin)) > 0) {
    cmd[strcspn(cmd, "\r\n")] = 0;
    char *arg = strchr(cmd, ' ');
    if (arg) *arg++ = 0;
    if (!strcmp(cmd, "QUIT")) break;
    if (!strcmp(cmd, "OPEN")) {
      lockstep_baud = arg ? atol(arg) : 0;
      reset_for_host();
    } else if (!strcmp(cmd, "BAUD")) {
      lockstep_baud = arg ? atol(arg) : 0;
    } else if (!strcmp(cmd, "RUN") && arg) {
      char *bytes = strchr(arg, ' ');
      if (bytes) *bytes++ = 0;
      hex_in(bytes);
      if (run_until(strtoull(arg, NULL, 10)) != 0) return 3;
    } else if (!strcmp(cmd, "FAULT") && arg && !strcmp(arg, "reset")) {
      unsigned long long t = now_us();
      avr_reset(avr);
      restarted(t, "brown-out");
    } else if (!strcmp(cmd, "FAULT") && arg && !strcmp(arg, "hang")) {
      hang();
    } else {
      fprintf(stderr, "unknown command: %s\n", cmd);
      printf("ERR %s\n", cmd);
      fflush(stdout);
      continue;
    }
    int m[6];
    motor_pins(avr, m);
    printf("DONE %llu %d %d %d %d %d %d %d %d %d %d %u %s\n", now_us(), servo_latched[0], servo_latched[1],
           servo_latched[2], servo_latched[3], m[0], m[1], m[2], m[3], m[4], m[5], resets, hex_out());
    fflush(stdout);
  }
  free(cmd);
  if (event_log) fclose(event_log);
  return 0;
}

int main(int argc, char **argv) {
  const char *elf = NULL, *log_path = NULL;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--log") && i + 1 < argc) log_path = argv[++i];
    else if (!strcmp(argv[i], "--free-running")) realtime = 0;
    else if (!strcmp(argv[i], "--lockstep")) lockstep = 1;
    else if (!strcmp(argv[i], "--boot-delay-ms") && i + 1 < argc) boot_delay_ms = atol(argv[++i]);
    else if (argv[i][0] != '-' && !elf) elf = argv[i];
    else { fprintf(stderr, "usage: %s FIRMWARE.elf [--log FILE] [--free-running] [--lockstep] [--boot-delay-ms MS]\n", argv[0]); return 2; }
  }
  if (!elf) { fprintf(stderr, "usage: %s FIRMWARE.elf [--log FILE] [--free-running] [--lockstep] [--boot-delay-ms MS]\n", argv[0]); return 2; }
  avr_global_logger_set(quiet_logger);
  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf, &fw) != 0) { fprintf(stderr, "cannot read firmware %s\n", elf); return 1; }
  avr = avr_make_mcu_by_name("atmega328p");
  if (!avr) { fprintf(stderr, "libsimavr has no atmega328p\n"); return 1; }
  avr_init(avr);
  avr->frequency = 16000000;
  avr_load_firmware(avr, &fw);
  avr->frequency = 16000000;
  if (log_path) {
    event_log = fopen(log_path, "w");
    if (!event_log) { perror(log_path); return 1; }
  }

  char name[256] = "";
  if (!lockstep) {
    int slave;
    if (openpty(&pty_master, &slave, name, NULL, NULL) < 0) { perror("openpty"); return 1; }
    struct termios tio;
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    close(slave); /* from now on the master sees POLLHUP while no host holds the port */
    open_watch = inotify_init1(IN_NONBLOCK);
    if (open_watch >= 0 && inotify_add_watch(open_watch, name, IN_OPEN) < 0) {
      close(open_watch);
      open_watch = -1;
    }
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
  }

  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~AVR_UART_FLAG_STDIO;
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_hook, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon_hook, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_hook, NULL);
  uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

  static const char *twi_names[2] = {"twi.pca9685.in", "twi.pca9685.out"};
  twi_irq = avr_alloc_irq(&avr->irq_pool, 0, 2, twi_names);
  avr_irq_register_notify(twi_irq + TWI_IRQ_OUTPUT, twi_hook, NULL);
  avr_connect_irq(twi_irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
  avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), twi_irq + TWI_IRQ_OUTPUT);
  avr_cycle_timer_register_usec(avr, SAMPLE_US, sample_motors, NULL);

  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  signal(SIGPIPE, SIG_IGN);
  logf_event("BOOT");
  if (lockstep) return lockstep_main();
  printf("PTY %s\n", name);
  fflush(stdout);

  struct timespec t0, t;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  unsigned long iter = 0;
  while (running) {
    int state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) {
      fprintf(stderr, "firmware stopped (state %d) at %llu us\n", state, now_us());
      return 3;
    }
    if ((++iter & 0xFF) == 0) {
      if ((iter & 0xFFF) == 0) watch_host();
      pump_input();
      if (realtime) {
        clock_gettime(CLOCK_MONOTONIC, &t);
        long long wall_us = (t.tv_sec - t0.tv_sec) * 1000000LL + (t.tv_nsec - t0.tv_nsec) / 1000;
        long long ahead = (long long)now_us() - wall_us;
        if (ahead > 200) usleep((useconds_t)ahead);
      }
    }
  }
  if (event_log) fclose(event_log);
  return 0;
}
