// Minimal board support for the smartbeam PIL target (Arm MPS2 AN386 in QEMU, Cortex-M4F): semihosting output
// and exit, the command line, SysTick as the step timer. Everything else (vector table, reset) is in bsp.c.
#pragma once

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

// Writes n bytes to the host's standard output (semihosting SYS_WRITE on ":tt").
void bsp_write(const char* buf, size_t n);
// Ends the program with this exit status (semihosting SYS_EXIT_EXTENDED: QEMU exits with it).
void bsp_exit(int status) __attribute__((noreturn));
// The semihosting command line (QEMU: the kernel's path, a space, then -append's text) into buf; 0 on success.
int bsp_cmdline(char* buf, size_t n);
// SysTick's current value: a 24-bit down-counter of the processor clock, free running (started by the reset
// handler with CLKSOURCE = 1 and the largest reload). Under QEMU -icount shift=0 one tick is a fixed number of
// instructions (calibrated by the PIL app, 40 on mps2-an386), so differences count instructions.
// On the host build of the PIL app (the same code, compared with the target) there is no such counter: 0.
#if defined(__arm__)
static inline uint32_t bsp_ticks(void) { return *(volatile uint32_t*)0xE000E018u; }
#else
static inline uint32_t bsp_ticks(void) { return 0u; }
#endif

#ifdef __cplusplus
}
#endif
