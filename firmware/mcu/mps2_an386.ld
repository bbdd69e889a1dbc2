/* Linker script of the smartbeam PIL target: Arm MPS2 AN386 (Cortex-M4F) as QEMU models it (-machine
 * mps2-an386: 4 MB of code memory at 0x0, 4 MB of SRAM at 0x20000000). The regions are cut to an STM32F407's
 * 1 MB of flash and 128 KB of main SRAM, so that what links here fits that part too.
 *
 * Flash: vector table, code, read-only data, the initial values of .data (copied to RAM by the reset handler).
 * RAM: .data, .bss (zeroed by the reset handler), then the stack, growing down from the top. No heap: there is
 * no .heap section and no _end/end symbol for an sbrk, so anything that tries to allocate fails to link. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

ENTRY(Reset_Handler)
_stack_top = ORIGIN(RAM) + LENGTH(RAM);

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text .text.*) . = ALIGN(4); } > FLASH
  .rodata : { *(.rodata .rodata.*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx .ARM.exidx.* .gnu.linkonce.armexidx.*) } > FLASH
  .init_array : {
    . = ALIGN(4);
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
  } > FLASH
  .data : {
    . = ALIGN(4);
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH
  _sidata = LOADADDR(.data);
  .bss (NOLOAD) : {
    . = ALIGN(4);
    _sbss = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM
  /* at least 16 KB left for the stack */
  ASSERT(_stack_top - _ebss >= 16K, "smartbeam PIL: less than 16 KB of RAM left for the stack")
  /DISCARD/ : { *(.ARM.attributes) *(.comment) }
}
