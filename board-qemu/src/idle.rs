//! Idle: the main loop hands its CPU back between polls.
//!
//! A board that spins in its main loop keeps its emulator's CPU busy even when it has
//! nothing to do; nested in the test VM, three spinning boards share the VM's two CPUs
//! with the test itself, and a board with work gets only its fair share of them.
//! [`Idle::pause_ns`] halts the CPU until the local APIC's one-shot timer wakes it.
//!
//! # The one interrupt window
//! The crate's interrupt policy (interrupts never enabled, see the crate docs) has one
//! exception, and it keeps the policy's reason: interrupts are enabled only by the
//! `sti; hlt` of `board_qemu_halt`, a leaf that uses no stack and is entered through a
//! real `call`. A caller keeps nothing live in its red zone across a call (the call
//! itself writes there), so the interrupt frame the CPU pushes below the return address
//! overwrites nothing. `sti` takes effect after the next instruction, so a timer that
//! expired before the `hlt` still wakes it: no wake-up is lost. The handler only
//! acknowledges the interrupt (EOI) and returns; `cli` follows the `hlt`. The IDT holds
//! only the timer and the spurious vector: any other interrupt or exception still
//! triple-faults, as without an IDT.
//!
//! QEMU's local APIC timer counts at 1 GHz with divide-by-1, so a count is a
//! nanosecond of the emulator's clock (real time under TCG; virtual time under
//! `-icount`, where a halt warps to the timer's deadline).

use core::ptr::{addr_of, addr_of_mut};

/// Vector of the local APIC timer.
pub const TIMER_VECTOR: u8 = 0x40;
/// Vector of the local APIC's spurious interrupt.
pub const SPURIOUS_VECTOR: u8 = 0xFF;

/// Local APIC registers (byte offsets from its base).
mod reg {
    pub const TPR: usize = 0x080;
    pub const EOI: usize = 0x0B0;
    pub const SVR: usize = 0x0F0;
    pub const LVT_TIMER: usize = 0x320;
    pub const INITIAL_COUNT: usize = 0x380;
    pub const DIVIDE: usize = 0x3E0;
}
/// SVR bit 8: APIC software enable.
const SVR_ENABLE: u32 = 1 << 8;
/// Divide configuration 0b1011: divide by 1.
const DIVIDE_BY_1: u32 = 0xB;
/// The default base of the local APIC (xAPIC mode); the handler's EOI write uses it.
const DEFAULT_APIC_BASE: u64 = 0xFEE0_0000;
/// IA32_APIC_BASE: base address and global enable (bit 11).
const IA32_APIC_BASE_MSR: u32 = 0x1B;

core::arch::global_asm!(
    r#"
    .section .text.idle, "ax"
    .code64
    .global board_qemu_halt
board_qemu_halt:
    sti
    hlt
    cli
    ret

    .global board_qemu_apic_timer_isr
board_qemu_apic_timer_isr:
    push %rax
    movabs $0xFEE000B0, %rax
    movl $0, (%rax)
    pop %rax
    iretq

    .global board_qemu_spurious_isr
board_qemu_spurious_isr:
    iretq
"#,
    options(att_syntax)
);

unsafe extern "C" {
    fn board_qemu_halt();
    fn board_qemu_apic_timer_isr();
    fn board_qemu_spurious_isr();
}

/// One 64-bit IDT gate.
#[derive(Clone, Copy)]
#[repr(C)]
struct Gate {
    offset_low: u16,
    selector: u16,
    ist: u8,
    attributes: u8,
    offset_mid: u16,
    offset_high: u32,
    reserved: u32,
}

impl Gate {
    const ABSENT: Gate = Gate {
        offset_low: 0,
        selector: 0,
        ist: 0,
        attributes: 0,
        offset_mid: 0,
        offset_high: 0,
        reserved: 0,
    };

    /// A present ring-0 interrupt gate (IF cleared on entry) to `handler`.
    fn interrupt(handler: u64, selector: u16) -> Gate {
        Gate {
            offset_low: handler as u16,
            selector,
            ist: 0,
            attributes: 0x8E,
            offset_mid: (handler >> 16) as u16,
            offset_high: (handler >> 32) as u32,
            reserved: 0,
        }
    }
}

#[repr(C, align(16))]
struct Idt([Gate; 256]);

static mut IDT: Idt = Idt([Gate::ABSENT; 256]);

#[repr(C, packed)]
struct Idtr {
    limit: u16,
    base: u64,
}

/// The halting idle of this board (see the module docs); `None` from [`Idle::init`]
/// when the CPU has no local APIC at the default base, and the loop spins as before.
#[derive(Debug)]
pub struct Idle {
    base: u64,
}

impl Idle {
    /// Installs the IDT and programs the local APIC for one-shot wake-ups. Call once,
    /// before the main loop.
    pub fn init() -> Option<Idle> {
        // CPUID.1:EDX bit 9: on-chip APIC.
        let edx = core::arch::x86_64::__cpuid(1).edx;
        if edx & (1 << 9) == 0 {
            return None;
        }
        let msr = rdmsr(IA32_APIC_BASE_MSR);
        let base = msr & 0xF_FFFF_F000;
        // The handler's EOI write is fixed at the default base; x2APIC mode (bit 10)
        // has no MMIO registers.
        if base != DEFAULT_APIC_BASE || msr & (1 << 11) == 0 || msr & (1 << 10) != 0 {
            return None;
        }
        let cs: u16;
        // SAFETY: reading CS has no side effects.
        unsafe { core::arch::asm!("mov {0:x}, cs", out(reg) cs, options(nomem, nostack)) };
        // SAFETY: interrupts are disabled and stay so outside `board_qemu_halt`; the
        // IDT is written once here, before it is loaded, and never again.
        unsafe {
            let idt = &mut *addr_of_mut!(IDT);
            idt.0[TIMER_VECTOR as usize] =
                Gate::interrupt(board_qemu_apic_timer_isr as *const () as u64, cs);
            idt.0[SPURIOUS_VECTOR as usize] =
                Gate::interrupt(board_qemu_spurious_isr as *const () as u64, cs);
            let idtr = Idtr {
                limit: (core::mem::size_of::<Idt>() - 1) as u16,
                base: addr_of!(IDT) as u64,
            };
            core::arch::asm!("lidt [{}]", in(reg) &idtr, options(readonly, nostack));
        }
        let idle = Idle { base };
        idle.write(reg::TPR, 0);
        idle.write(reg::SVR, SVR_ENABLE | u32::from(SPURIOUS_VECTOR));
        idle.write(reg::DIVIDE, DIVIDE_BY_1);
        // One-shot mode (bits 17-18 = 0), not masked.
        idle.write(reg::LVT_TIMER, u32::from(TIMER_VECTOR));
        idle.write(reg::EOI, 0);
        Some(idle)
    }

    /// Halts until about `ns` nanoseconds of the emulator's clock have passed (at
    /// most `u32::MAX`); returns at once for 0.
    pub fn pause_ns(&self, ns: u32) {
        if ns == 0 {
            return;
        }
        self.write(reg::INITIAL_COUNT, ns);
        // SAFETY: see the module docs: the only place interrupts are enabled, a leaf
        // entered through a real call; the timer's gate is installed.
        unsafe { board_qemu_halt() };
    }

    fn write(&self, offset: usize, value: u32) {
        // SAFETY: the local APIC's registers are identity-mapped (first 4 GiB) and
        // 32-bit aligned; the board owns the APIC.
        unsafe { core::ptr::write_volatile((self.base as usize + offset) as *mut u32, value) }
    }
}

fn rdmsr(msr: u32) -> u64 {
    let (lo, hi): (u32, u32);
    // SAFETY: IA32_APIC_BASE exists wherever CPUID reports an APIC.
    unsafe {
        core::arch::asm!("rdmsr", in("ecx") msr, out("eax") lo, out("edx") hi, options(nomem, nostack))
    };
    (u64::from(hi) << 32) | u64::from(lo)
}
