/*
 * Linker script: STM32F411CE ("Black Pill"), pdfs firmware.
 *
 * Memory (RM0383 rev 3, section 3.3 "Embedded Flash memory", table 5; section 2.3 "Memory map"):
 *   Flash 512 KB at 0x08000000: sectors 0-3 are 16 KB each (0x08000000-0x0800FFFF),
 *   sector 4 is 64 KB (0x08010000-0x0801FFFF), sectors 5-7 are 128 KB each.
 *   SRAM 128 KB at 0x20000000.
 *
 * Layout:
 *   FLASH  sectors 0-3 (64 KB): the whole image. The linker fails if it grows past them.
 *   POLICY sector 4 (64 KB): policy storage (the int8 policy blob received over serial is
 *          erased/programmed here by the HAL). Reserved as a NOLOAD region: never part of
 *          the image, not in firmware.bin, not erased by flashing the image with st-flash
 *          (which erases only the sectors it writes).
 *   Sectors 5-7 are unused.
 *   RAM: .data, .bss, .noinit from the bottom; the main stack grows down from the top.
 */

ENTRY(Reset_Handler)

__flash_total_size = 512K;       /* the part's flash, for reference */
__stack_min_size   = 4K;         /* link fails if static RAM leaves less than this for the stack */

MEMORY
{
  FLASH  (rx)  : ORIGIN = 0x08000000, LENGTH = 64K    /* sectors 0-3: the image */
  POLICY (r)   : ORIGIN = 0x08010000, LENGTH = 64K    /* sector 4: policy storage */
  RAM    (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

/* Used by the HAL's flash driver and by the policy loader. */
__policy_storage_start = ORIGIN(POLICY);
__policy_storage_size  = LENGTH(POLICY);
__policy_storage_end   = ORIGIN(POLICY) + LENGTH(POLICY);

_estack = ORIGIN(RAM) + LENGTH(RAM);  /* initial main stack pointer (full descending) */

SECTIONS
{
  .isr_vector :
  {
    . = ALIGN(4);
    KEEP(*(.isr_vector))
    . = ALIGN(4);
  } > FLASH

  .text :
  {
    . = ALIGN(4);
    *(.text)
    *(.text*)
    *(.glue_7)
    *(.glue_7t)
    *(.eh_frame)
    KEEP(*(.init))
    KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  .rodata :
  {
    . = ALIGN(4);
    *(.rodata)
    *(.rodata*)
    . = ALIGN(4);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH

  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > FLASH

  .preinit_array :
  {
    PROVIDE_HIDDEN(__preinit_array_start = .);
    KEEP(*(.preinit_array*))
    PROVIDE_HIDDEN(__preinit_array_end = .);
  } > FLASH

  .init_array :
  {
    PROVIDE_HIDDEN(__init_array_start = .);
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array*))
    PROVIDE_HIDDEN(__init_array_end = .);
  } > FLASH

  .fini_array :
  {
    PROVIDE_HIDDEN(__fini_array_start = .);
    KEEP(*(SORT(.fini_array.*)))
    KEEP(*(.fini_array*))
    PROVIDE_HIDDEN(__fini_array_end = .);
  } > FLASH

  /* Initialised data: runs from RAM, its initial values are stored in flash at _sidata. */
  _sidata = LOADADDR(.data);
  .data :
  {
    . = ALIGN(4);
    _sdata = .;
    *(.data)
    *(.data*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT> FLASH

  .bss :
  {
    . = ALIGN(4);
    _sbss = .;
    *(.bss)
    *(.bss*)
    *(COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM

  /* Not zeroed at reset (e.g. a reset-reason record that survives a watchdog reset). */
  .noinit (NOLOAD) :
  {
    . = ALIGN(4);
    *(.noinit)
    *(.noinit*)
    . = ALIGN(4);
    _end_static_ram = .;
  } > RAM

  /* Sector 4. Variables placed with __attribute__((section(".policy_storage"))) get
     addresses here but no content in the image. */
  .policy_storage (NOLOAD) :
  {
    KEEP(*(.policy_storage*))
  } > POLICY

  /* For newlib's _sbrk (nosys): the heap is empty by design (no dynamic allocation). */
  PROVIDE(end = _end_static_ram);
  PROVIDE(_end = _end_static_ram);

  .ARM.attributes 0 : { *(.ARM.attributes) }
}

ASSERT(_end_static_ram + __stack_min_size <= _estack,
       "stm32f411.ld: static RAM leaves less than __stack_min_size for the stack")
ASSERT(LOADADDR(.data) + SIZEOF(.data) <= ORIGIN(FLASH) + LENGTH(FLASH),
       "stm32f411.ld: the image does not fit flash sectors 0-3 (64 KB)")
