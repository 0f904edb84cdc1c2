//! PVH entry: 32-bit protected mode -> 64-bit long mode -> `board_qemu_main`.
//!
//! QEMU (`-kernel image.elf`) finds the `XEN_ELFNOTE_PHYS32_ENTRY` note and enters
//! `pvh_start` in 32-bit protected mode with paging off and interrupts disabled. The stub
//! zeroes `.bss`, identity-maps the first 4 GiB with 2 MiB pages (RAM and the PCI
//! hole, where the flash BAR lives; TCG ignores memory types), enables PAE, SSE
//! (`CR4.OSFXSR | CR4.OSXMMEXCPT`, `CR0.EM/TS` clear, `CR0.MP` set) and long mode, loads a
//! flat GDT and far-jumps to 64-bit code, which sets a 16-byte aligned stack and calls the
//! Rust entry defined by [`crate::entry!`].
//!
//! `slot_start` (the ELF entry point) is the 64-bit entry used when the boot stage
//! loaded the image from a flash slot and jumps to it in long mode with its own
//! paging, GDT and SSE state, `rdi` = [`crate::handoff::HANDOFF_MAGIC`] and `rsi` =
//! the handoff word: it keeps both in `board_qemu_handoff` (after zeroing `.bss`),
//! builds this image's own page tables and GDT and continues like the PVH path.
//!
//! Interrupts stay disabled for the whole life of the image except in the idle halt
//! (see the crate docs, "Interrupt policy"): the IDT has no exception gates, so any CPU
//! exception triple-faults and QEMU (`-no-reboot`) exits with status 0, which the
//! harness treats as "no result".

core::arch::global_asm!(
    r#"
    .section .note.pvh, "a"
    .balign 4
    .long 4
    .long 8
    .long 18
    .asciz "Xen"
    .balign 4
    .quad pvh_start
    .balign 4

    .section .bss.boot, "aw", @nobits
    .balign 4096
boot_pml4:
    .skip 4096
boot_pdpt:
    .skip 4096
boot_pd:
    .skip 16384
    .balign 8
    .global board_qemu_handoff
board_qemu_handoff:
    .skip 16
    .balign 16
boot_stack_bottom:
    .skip 65536
boot_stack_top:

    .section .rodata
    .balign 16
boot_gdt:
    .quad 0
    .quad 0x00af9a000000ffff
    .quad 0x00cf92000000ffff
boot_gdt_end:
    .balign 16
boot_gdt_ptr:
    .word boot_gdt_end - boot_gdt - 1
    .long boot_gdt
    .long 0

    .section .text.boot, "ax"
    .code32
    .global pvh_start
pvh_start:
    cli
    cld
    mov $boot_stack_top, %esp

    /* zero .bss (page tables and stack included) */
    mov $__bss_start, %edi
    mov $__bss_end, %ecx
    sub %edi, %ecx
    xor %eax, %eax
    rep stosb

    /* 4 PDs: 2048 x 2 MiB identity pages (present | write | page size) */
    mov $boot_pd, %edi
    mov $0x83, %eax
    mov $2048, %ecx
1:
    mov %eax, (%edi)
    movl $0, 4(%edi)
    add $0x200000, %eax
    add $8, %edi
    loop 1b

    /* PDPT entries 0..3 -> the four PDs */
    mov $boot_pdpt, %edi
    mov $boot_pd, %eax
    or $3, %eax
    mov $4, %ecx
3:
    mov %eax, (%edi)
    movl $0, 4(%edi)
    add $4096, %eax
    add $8, %edi
    loop 3b

    mov $boot_pdpt, %eax
    or $3, %eax
    mov %eax, boot_pml4

    mov $boot_pml4, %eax
    mov %eax, %cr3

    /* CR4: PAE | OSFXSR | OSXMMEXCPT */
    mov %cr4, %eax
    or $0x620, %eax
    mov %eax, %cr4

    /* EFER.LME */
    mov $0xC0000080, %ecx
    rdmsr
    or $0x100, %eax
    wrmsr

    /* CR0: PG | MP | PE, EM and TS clear */
    mov %cr0, %eax
    and $0xFFFFFFF3, %eax
    or $0x80000003, %eax
    mov %eax, %cr0

    lgdt boot_gdt_ptr
    ljmp $0x08, $boot_long_mode

    .code64
    .global slot_start
slot_start:
    cli
    cld
    mov %rdi, %r12
    mov %rsi, %r13
    /* zero .bss (the boot stage's stack and tables are outside this image) */
    mov $__bss_start, %rdi
    mov $__bss_end, %rcx
    sub %rdi, %rcx
    xor %eax, %eax
    rep stosb
    mov %r12, board_qemu_handoff(%rip)
    mov %r13, board_qemu_handoff+8(%rip)

    mov $boot_pd, %rdi
    mov $0x83, %eax
    mov $2048, %ecx
4:
    mov %rax, (%rdi)
    add $0x200000, %rax
    add $8, %rdi
    loop 4b
    mov $boot_pdpt, %rdi
    mov $boot_pd, %eax
    or $3, %eax
    mov $4, %ecx
5:
    mov %rax, (%rdi)
    add $4096, %rax
    add $8, %rdi
    loop 5b
    mov $boot_pdpt, %eax
    or $3, %eax
    mov %rax, boot_pml4(%rip)
    mov $boot_pml4, %eax
    mov %rax, %cr3

    /* SSE on (the boot stage set it too; this image does not rely on that) */
    mov %cr4, %rax
    or $0x620, %rax
    mov %rax, %cr4
    mov %cr0, %rax
    and $-13, %rax
    or $0x2, %rax
    mov %rax, %cr0

    lgdt boot_gdt_ptr(%rip)
    pushq $0x08
    lea boot_long_mode(%rip), %rax
    push %rax
    lretq

boot_long_mode:
    mov $0x10, %ax
    mov %ax, %ds
    mov %ax, %es
    mov %ax, %ss
    mov %ax, %fs
    mov %ax, %gs
    movabs $boot_stack_top, %rsp
    and $-16, %rsp
    fninit
    xor %ebp, %ebp
    call board_qemu_main
2:
    cli
    hlt
    jmp 2b
"#,
    options(att_syntax)
);
