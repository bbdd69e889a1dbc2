// Minimal board support for the smartbeam PIL target: the vector table, the reset handler (FPU enable, .data
// copy, .bss zero, static constructors, SysTick start, main, exit), fault handlers that report and exit, and the
// semihosting calls of bsp.h. Nothing here allocates: the linker script has no heap.
#include "bsp.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _stack_top;
extern void (*__init_array_start[])(void);
extern void (*__init_array_end[])(void);
int main(void);

enum {
  SYS_OPEN = 0x01,
  SYS_WRITE = 0x05,
  SYS_GET_CMDLINE = 0x15,
  SYS_EXIT_EXTENDED = 0x20,
  ADP_STOPPED_APPLICATION_EXIT = 0x20026,
};

// A semihosting call: operation in r0, its argument block in r1, the result in r0 (BKPT 0xAB on M-profile).
static int semihost(int op, void* arg) {
  register int r0 __asm__("r0") = op;
  register void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static int stdout_handle = -1;

void bsp_write(const char* buf, size_t n) {
  if (stdout_handle < 0) {
    uint32_t open_args[3] = {(uint32_t)":tt", 4u /* "w" */, 3u /* strlen(":tt") */};
    stdout_handle = semihost(SYS_OPEN, open_args);
  }
  uint32_t args[3] = {(uint32_t)stdout_handle, (uint32_t)buf, (uint32_t)n};
  semihost(SYS_WRITE, args);
}

void bsp_exit(int status) {
  uint32_t args[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
  for (;;) semihost(SYS_EXIT_EXTENDED, args);
}

int bsp_cmdline(char* buf, size_t n) {
  uint32_t args[2] = {(uint32_t)buf, (uint32_t)n};
  return semihost(SYS_GET_CMDLINE, args);
}

static void report_fault(const char* what) {
  const char* p = what;
  while (*p) ++p;
  bsp_write(what, (size_t)(p - what));
  bsp_exit(3);
}
void NMI_Handler(void) { report_fault("smartbeam PIL: NMI\n"); }
void HardFault_Handler(void) { report_fault("smartbeam PIL: HardFault\n"); }
void MemManage_Handler(void) { report_fault("smartbeam PIL: MemManage fault\n"); }
void BusFault_Handler(void) { report_fault("smartbeam PIL: BusFault\n"); }
void UsageFault_Handler(void) { report_fault("smartbeam PIL: UsageFault (an FPU instruction before CPACR?)\n"); }
void Default_Handler(void) { report_fault("smartbeam PIL: unexpected exception\n"); }

// Runs before the FPU is on: integer code only (the loops below compile to word loads and stores).
void Reset_Handler(void) {
  // FPU: full access to CP10 and CP11 (CPACR bits 20-23), before any floating-point instruction.
  *(volatile uint32_t*)0xE000ED88u |= 0xFu << 20;
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  // .data from its load address in flash (newlib's crt0 would not), .bss to zero.
  for (uint32_t *src = &_sidata, *dst = &_sdata; dst < &_edata;) *dst++ = *src++;
  for (uint32_t* dst = &_sbss; dst < &_ebss;) *dst++ = 0u;
  // SysTick: reload 2^24 - 1, CLKSOURCE = processor clock, enabled, no interrupt.
  *(volatile uint32_t*)0xE000E014u = 0x00FFFFFFu;
  *(volatile uint32_t*)0xE000E018u = 0u;
  *(volatile uint32_t*)0xE000E010u = 0x5u;
  for (void (**f)(void) = __init_array_start; f < __init_array_end; ++f) (*f)();
  bsp_exit(main());
}

typedef void (*Vector)(void);
__attribute__((section(".isr_vector"), used)) const Vector bsp_vectors[16] = {
    (Vector)(&_stack_top), Reset_Handler,      NMI_Handler,     HardFault_Handler,
    MemManage_Handler,     BusFault_Handler,   UsageFault_Handler, 0,
    0,                     0,                  0,               Default_Handler /* SVC */,
    Default_Handler,       0,                  Default_Handler /* PendSV */, Default_Handler /* SysTick */};
