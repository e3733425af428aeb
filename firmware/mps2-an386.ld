/* Linker script for QEMU's mps2-an386 (Cortex-M4 FPGA image AN386): code in
 * ZBT SSRAM1 at 0x00000000, data in SSRAM2/3 at 0x20000000. The board has
 * 4 MB of each; the regions are cut to the nRF52832's 512 KB flash and 64 KB
 * RAM so that a build that would not fit the real node fails to link.
 * No heap: there is no `end` symbol and no heap section, and no _sbrk is
 * linked, so anything that calls malloc fails the link. */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 64K
}

STACK_SIZE = 16K;

SECTIONS
{
  .text :
  {
    KEEP(*(.isr_vector))
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
    __preinit_array_start = .;
    KEEP(*(.preinit_array))
    __preinit_array_end = .;
    __init_array_start = .;
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array))
    __init_array_end = .;
    . = ALIGN(4);
  } > FLASH

  /* Unwind tables of libgcc/newlib objects (never used: no exceptions). */
  .ARM.exidx :
  {
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
  } > FLASH

  . = ALIGN(4);
  __data_load = .;
  .data : AT(__data_load)
  {
    __data_start = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end = .;
  } > RAM

  .bss (NOLOAD) :
  {
    __bss_start = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    __bss_end = .;
  } > RAM

  /* The stack sits at the top of RAM; the startup code paints it so the
   * firmware can report its high-water mark. */
  .stack (NOLOAD) :
  {
    . = ALIGN(8);
    __stack_bottom = .;
    . = . + STACK_SIZE;
    __stack_top = .;
  } > RAM

  ASSERT(__stack_top <= ORIGIN(RAM) + LENGTH(RAM), "RAM overflow")

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
