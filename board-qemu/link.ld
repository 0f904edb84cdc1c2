/* Bare-metal x86_64 image for QEMU. QEMU (-kernel) enters it through the PVH ELF
 * note (32-bit `pvh_start`); the boot stage loads it from a flash slot and jumps to
 * the ELF entry (64-bit `slot_start`). Applications link at 4 MiB, above the boot
 * stage, which build.rs links at 1 MiB (--defsym IMAGE_BASE). */
ENTRY(slot_start)

PHDRS
{
    image PT_LOAD FLAGS(7);
    note  PT_NOTE FLAGS(4);
}

SECTIONS
{
    . = DEFINED(IMAGE_BASE) ? IMAGE_BASE : 0x400000;
    __image_start = .;

    .text : {
        KEEP(*(.text.boot))
        *(.text .text.*)
    } :image

    .rodata : ALIGN(16) {
        *(.rodata .rodata.*)
    } :image

    .note.pvh : ALIGN(4) {
        KEEP(*(.note.pvh))
    } :image :note

    .data : ALIGN(16) {
        *(.data .data.*)
        *(.got .got.*)
    } :image

    .bss (NOLOAD) : ALIGN(4096) {
        __bss_start = .;
        *(.bss.boot)
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(16);
        __bss_end = .;
    } :image

    __image_end = .;

    /DISCARD/ : {
        *(.eh_frame*)
        *(.note.gnu*)
        *(.comment)
        *(.interp)
        *(.dynamic)
        *(.dynsym)
        *(.dynstr)
        *(.gnu.hash)
        *(.hash)
    }
}
