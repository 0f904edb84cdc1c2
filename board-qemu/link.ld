/* Bare-metal x86_64 image for QEMU, entered through the PVH ELF note (32-bit entry). */
ENTRY(pvh_start)

PHDRS
{
    image PT_LOAD FLAGS(7);
    note  PT_NOTE FLAGS(4);
}

SECTIONS
{
    . = 0x100000;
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
